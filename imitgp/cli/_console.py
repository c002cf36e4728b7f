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
