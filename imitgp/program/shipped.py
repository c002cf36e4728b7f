"""The grammars and controllers shipped inside the package, found by name.

Read with :mod:`importlib.resources`, so they are there in any install (a wheel, a
zip, an editable checkout). Recipes, ``load_grammar`` and ``Program.load`` accept a
shipped name (``"command"``, ``"reference-flow-balance"``) wherever they accept a
file: a name is a bare word (no folder, no extension) that is not a file there.

``grammars/``
    Table 2 of the paper per structure (``command``, ``free``, ``restricted-command``,
    ``restricted-detection``) and an extension (``command-morphology``).
``controllers/``
    Hand-designed reference controllers (Fig. 1's flow balance, for the command and
    free structures) and an evolved example.
"""

from __future__ import annotations

import os
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path

__all__ = ["controller", "controllers", "grammar", "grammars", "is_name", "read_text"]

_ROOT = resources.files("imitgp.program")


def _names(folder: str, suffix: str) -> list[str]:
    return sorted(entry.name[: -len(suffix)] for entry in (_ROOT / folder).iterdir()
                  if entry.name.endswith(suffix))


def grammars() -> list[str]:
    """Names of the shipped grammars, sorted."""
    return _names("grammars", ".toml")


def controllers() -> list[str]:
    """Names of the shipped controllers (programs), sorted."""
    return _names("controllers", ".json")


def is_name(value: str | os.PathLike) -> bool:
    """Whether ``value`` reads as a shipped name rather than a path: one word, no suffix."""
    text = os.fspath(value)
    return bool(text) and os.sep not in text and "/" not in text and not Path(text).suffix


def grammar(name: str) -> Traversable | None:
    """The shipped grammar called ``name`` (a readable resource), or None."""
    return _ROOT / "grammars" / f"{name}.toml" if name in grammars() else None


def controller(name: str) -> Traversable | None:
    """The shipped controller called ``name`` (a readable resource), or None."""
    return _ROOT / "controllers" / f"{name}.json" if name in controllers() else None


_KINDS = {"grammar": ("grammars", ".toml"), "program": ("controllers", ".json")}


def read_text(path_or_name: str | os.PathLike, kind: str) -> tuple[str, str]:
    """The text of the file ``path_or_name``, or of the shipped ``kind`` (``"grammar"`` or
    ``"program"``) it names, and where it came from (for messages: the path, or
    ``command.toml (shipped)``).

    Raises
    ------
    ValueError
        One line naming the file: no such file (listing the shipped names), not UTF-8, unreadable.
    """
    folder, suffix = _KINDS[kind]
    path = Path(path_or_name)
    name = os.fspath(path_or_name)
    if is_name(name) and not path.exists() and name in _names(folder, suffix):
        return (_ROOT / folder / f"{name}{suffix}").read_text(encoding="utf-8"), f"{name}{suffix} (shipped)"
    if not path.is_file():
        raise ValueError(f"{path}: no such {kind} file (shipped {folder}: {', '.join(_names(folder, suffix))})")
    try:
        return path.read_text(encoding="utf-8"), str(path)
    except UnicodeDecodeError:
        raise ValueError(f"{path}: not a {kind} (not UTF-8 text)") from None
    except OSError as error:
        raise ValueError(f"{path}: cannot read ({error.strerror})") from None
