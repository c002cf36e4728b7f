"""Console helpers shared by the commands: progress bars and one-line messages."""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Callable, Iterator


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


def _cell(value) -> str:
    import math

    return "-" if value is None or (isinstance(value, float) and not math.isfinite(value)) else f"{value:.2f}"


def score_table(rows: list[tuple[str, str, dict]]) -> str:
    """Rows of (set, who, scores with F, Y, rmse_forward, rmse_yaw) as an aligned table."""
    lines = [f"{'set':<11} {'':<9} {'F (cm/s)':>9} {'Y (deg/s)':>10} {'RMSE fwd':>9} {'RMSE yaw':>9}"]
    previous = None
    for which, who, scores in rows:
        lines.append(f"{which if which != previous else '':<11} {who:<9} {_cell(scores.get('F')):>9} "
                     f"{_cell(scores.get('Y')):>10} {_cell(scores.get('rmse_forward')):>9} "
                     f"{_cell(scores.get('rmse_yaw')):>9}")
        previous = which
    return "\n".join(lines)
