"""The error hierarchy of imitgp.

Every error a user can cause derives from :class:`ImitgpError`; the CLI prints its
message as one line and exits with code 2. Messages say what went wrong, the bad
value, and how to fix it.
"""

from __future__ import annotations

__all__ = [
    "DatasetError",
    "EvaluationError",
    "GrammarError",
    "ImitgpError",
    "ImportSourceError",
    "OptionError",
    "OutputError",
    "ProgramError",
    "RecipeError",
    "RunError",
    "RunInterrupted",
    "WorldError",
]


class ImitgpError(Exception):
    """Base class of all errors caused by user input."""


class DatasetError(ImitgpError):
    """A dataset file is missing, unreadable, malformed, or lacks what was asked."""


class ImportSourceError(ImitgpError):
    """A source handed to ``imitgp record`` (video, CSV, bag, tub) cannot be used."""


class OptionError(ImitgpError):
    """A command-line option's value is out of range (the message names the option)."""


class OutputError(ImitgpError):
    """An output cannot be written where asked: it is an input, exists (without --force),
    or its folder is missing."""


class WorldError(ImitgpError):
    """A world file of the built-in simulator is malformed."""


class RecipeError(ImitgpError):
    """An experiment recipe is malformed."""


class RunError(ImitgpError):
    """A run directory is missing, damaged, or belongs to another recipe, seed or dataset."""


class GrammarError(ImitgpError):
    """A grammar file is malformed."""


class ProgramError(ImitgpError):
    """A program (JSON) is malformed or refers to unknown primitives."""


class EvaluationError(ImitgpError):
    """A program cannot be evaluated on the given data."""


class RunInterrupted(ImitgpError):
    """An evolution was stopped (Ctrl-C) after checkpointing its last complete generation."""
