"""Writing files so that a reader never sees half of one: write a temporary, then rename.

Every output imitgp writes whole (programs, run records, reports' text, exports)
goes through :func:`atomic_write`: the content goes to ``<name>.part`` beside the
target, is flushed to disk, and replaces the target in one ``os.replace``. A crash,
a full disk or a Ctrl-C leaves the old file (or none) and no ``.part``: the
partial file is removed when writing fails.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO

__all__ = ["atomic_write", "atomic_write_text", "atomic_write_with", "partial_path"]


def partial_path(path: str | os.PathLike) -> Path:
    """Where :func:`atomic_write` writes before renaming: ``<path>.part``."""
    path = Path(path)
    return path.with_name(path.name + ".part")


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike, mode: str = "w") -> Iterator[IO]:
    """Open a temporary file for ``path``; on a clean exit it replaces ``path``.

    ``mode`` is ``"w"`` (text, UTF-8) or ``"wb"``. On an exception the temporary file
    is removed and ``path`` is left as it was.
    """
    path = Path(path)
    partial = partial_path(path)
    try:
        with open(partial, mode, **({} if "b" in mode else {"encoding": "utf-8"})) as file:
            yield file
            file.flush()
            os.fsync(file.fileno())
        os.replace(partial, path)
    except BaseException:
        with contextlib.suppress(OSError):
            partial.unlink()
        raise


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` to ``path`` atomically (see :func:`atomic_write`)."""
    with atomic_write(path) as file:
        file.write(text)
    return Path(path)


def atomic_write_with(path: str | os.PathLike, write: Callable[[Path], object]) -> Path:
    """Let ``write(temporary_path)`` make the file (a library that wants a path, e.g.
    pyarrow), then rename it over ``path``; the temporary is removed on failure."""
    path = Path(path)
    partial = partial_path(path)
    try:
        write(partial)
        os.replace(partial, path)
    except BaseException:
        with contextlib.suppress(OSError):
            partial.unlink()
        raise
    return path
