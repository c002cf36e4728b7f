"""Console helpers shared by the commands: progress bars and one-line messages."""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Callable, Iterator


def checked(check: Callable, value, what: str):
    """``check(value, what)``, its ValueError turned into a one-line OptionError."""
    from imitgp.errors import OptionError

    try:
        return check(value, what)
    except ValueError as error:
        raise OptionError(str(error)) from None


def finite_range(value: float | None, what: str, *, low: float, high: float, low_open: bool = True) -> float | None:
    """``value`` (None passes) if finite and in (low, high] (or [low, high]); else OptionError."""
    import math

    from imitgp.errors import OptionError

    if value is None:
        return None
    above = value > low if low_open else value >= low
    if not (math.isfinite(value) and above and value <= high):
        interval = f"{'(' if low_open else '['}{low:g}, {high:g}]"
        raise OptionError(f"{what} must be a number in {interval}, got {value}")
    return value


def info(message: str) -> None:
    """A status line on stderr (stdout stays for results, e.g. --json)."""
    print(message, file=sys.stderr)


@contextlib.contextmanager
def progress_bar(description: str, total: int | None = None) -> Iterator[Callable[[int], None]]:
    """A rich progress bar on stderr; yields ``update(completed)``. Quiet when not a TTY."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    console = Console(stderr=True)
    columns = [TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn()]
    with Progress(*columns, console=console, transient=True, disable=not console.is_terminal) as bar:
        task = bar.add_task(description, total=total)

        def update(completed: int) -> None:
            bar.update(task, completed=completed)

        yield update


HEADERS = {"F": "F (cm/s)", "Y": "Y (deg/s)", "rmse_forward": "RMSE fwd", "rmse_yaw": "RMSE yaw", "time": "time (s)", "d_min": "d_min (m)",
           "G": "G (s)", "C": "C (s)", "reached": "reached", "size": "nodes"}


def _cell(value) -> str:
    import math

    return "-" if value is None or (isinstance(value, float) and not math.isfinite(value)) else f"{value:.2f}"


def score_table(rows: list[tuple[str, str, dict]], columns: tuple[str, ...] = ("F", "Y", "rmse_forward", "rmse_yaw"),
                first: str = "set") -> str:
    """Rows of (set, who, scores by name) as an aligned table of ``columns``."""
    widths = [max(len(HEADERS.get(c, c)), 8) for c in columns]
    lines = [f"{first:<11} {'':<9} " + " ".join(f"{HEADERS.get(c, c):>{w}}" for c, w in zip(columns, widths))]
    previous = None
    for which, who, scores in rows:
        cells = " ".join(f"{_cell(scores.get(c)):>{w}}" for c, w in zip(columns, widths))
        lines.append(f"{which if which != previous else '':<11} {who:<9} {cells}")
        previous = which
    return "\n".join(lines)
