"""Writing files so that a reader never sees half of one, and never loses one.

Every output imitgp writes whole (programs, run records, reports' text, exports)
goes through :func:`atomic_write`: the content goes to ``<name>.part`` beside the
target, is flushed to disk, and replaces the target in one ``os.replace``. A crash,
a full disk or a Ctrl-C leaves the old file (or none) and no ``.part``: the
partial file is removed when writing fails. Libraries that choose a format by the
file's extension (OpenCV's video and image writers) write ``<stem>.part<suffix>``.

Before writing, :func:`check_output` refuses an output that is one of the command's
inputs, an existing file without ``--force``, or a place that is not a folder.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO

from imitgp.errors import OutputError

__all__ = ["atomic_write", "atomic_write_text", "atomic_write_with", "check_output", "partial_path"]


def partial_path(path: str | os.PathLike, *, keep_suffix: bool = False) -> Path:
    """Where :func:`atomic_write` writes before renaming: ``<path>.part`` (or
    ``<stem>.part<suffix>`` with ``keep_suffix``, for writers that go by the extension)."""
    path = Path(path)
    if keep_suffix and path.suffix:
        return path.with_name(f"{path.stem}.part{path.suffix}")
    return path.with_name(path.name + ".part")


def check_output(path: str | os.PathLike, *, force: bool = False, inputs: tuple = (), what: str = "") -> Path:
    """Refuse an output that would lose data; returns it as a Path.

    Parameters
    ----------
    path : path
        The file the command will write.
    force : bool
        Whether the user allowed replacing an existing file (``--force``).
    inputs : tuple of (path, str)
        The command's inputs and what each is (``"the dataset being read"``): never replaced,
        even with ``force``.
    what : str
        The option that named it, for the message (``"--csv"``).

    Raises
    ------
    OutputError
        ``path`` is an input, exists and ``force`` is not given, is a folder, or its
        folder is missing or a file.
    """
    path = Path(path)
    option = f"{what} " if what else ""
    for source, role in inputs:
        if source is not None and _same_file(path, Path(source)):
            raise OutputError(f"{option}{path}: is {role}; write the output elsewhere")
    if path.is_dir():
        raise OutputError(f"{option}{path}: is a folder; give a file name")
    if path.exists() and not force:
        raise OutputError(f"{option}{path}: exists already; use --force to replace it")
    parent = path.parent
    if parent.exists() and not parent.is_dir():
        raise OutputError(f"{option}{path}: cannot be written, {parent} is a file, not a folder")
    if not parent.exists():
        raise OutputError(f"{option}{path}: cannot be written, the folder {parent} does not exist")
    return path


def _same_file(a: Path, b: Path) -> bool:
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b)
    except OSError:
        return a.resolve() == b.resolve()


@contextlib.contextmanager
def _replacing(path: Path, partial: Path) -> Iterator[None]:
    """The block writes ``partial``; then it replaces ``path``. On any failure ``partial``
    is removed, and an OSError of the writing names ``path`` (the user's file)."""
    try:
        yield
        os.replace(partial, path)
    except OSError as error:
        with contextlib.suppress(OSError):
            partial.unlink()
        if error.filename is None or str(error.filename) == str(partial):
            raise OSError(error.errno, error.strerror or str(error), str(path)) from None
        raise
    except BaseException:
        with contextlib.suppress(OSError):
            partial.unlink()
        raise


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike, mode: str = "w") -> Iterator[IO]:
    """Open a temporary file for ``path``; on a clean exit it replaces ``path``.

    ``mode`` is ``"w"`` (text, UTF-8) or ``"wb"``. On an exception the temporary file
    is removed and ``path`` is left as it was.
    """
    path = Path(path)
    partial = partial_path(path)
    with _replacing(path, partial):
        with open(partial, mode, **({} if "b" in mode else {"encoding": "utf-8"})) as file:
            yield file
            file.flush()
            os.fsync(file.fileno())


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` to ``path`` atomically (see :func:`atomic_write`)."""
    with atomic_write(path) as file:
        file.write(text)
    return Path(path)


def atomic_write_with(path: str | os.PathLike, write: Callable[[Path], object], *,
                      keep_suffix: bool = False) -> Path:
    """Let ``write(temporary_path)`` make the file (a library that wants a path, e.g.
    pyarrow, or OpenCV with ``keep_suffix``), then rename it over ``path``; the
    temporary is removed on failure."""
    path = Path(path)
    partial = partial_path(path, keep_suffix=keep_suffix)
    with _replacing(path, partial):
        write(partial)
    return path
