"""Evaluations as plug-ins: named objectives, a picklable description, one score record.

An *evaluation* scores programs and names its objectives (all minimised, NaN for a
failed program): imitation of recorded driving has F and Y (formula 3), goal
reaching in a simulated world G and C (formula 2). Everything above (executors,
the engine, the run directory, the progress display, reports) works from those
names, never from a particular evaluation.

A recipe (or ``imitgp eval``) builds an :class:`EvaluationSpec`: a frozen, picklable
description (a dataset and its clips, or a world and its courses) that executors
hand to their workers, where :meth:`EvaluationSpec.build` makes the evaluator once.
An evaluator is called with a program and gives a :class:`Score`.

A new evaluation is one module with a spec and an evaluator, registered in
:data:`KINDS` by the name recipes use (``[[phases]] evaluation = "goal"``), plus its
recipe table (:attr:`EvaluationSpec.table`).
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar, Protocol

from imitgp.errors import RecipeError

__all__ = ["KINDS", "EvaluationSpec", "Evaluator", "Key", "Score", "list_of", "spec_class"]

KINDS: dict[str, str] = {
    "imitation": "imitgp.evaluate.imitation:ImitationSpec",
    "goal": "imitgp.sim.goal:GoalSpec",
}
"""Evaluation name -> ``module:SpecClass`` (imported when first asked for)."""


@dataclass(frozen=True)
class Key:
    """A recipe key: its type (a type, or ``("list", type)``), default, meaning, allowed values,
    minimum and maximum. Evaluations declare their recipe table with these
    (:attr:`EvaluationSpec.TABLE`)."""

    kind: Any
    default: Any
    doc: str
    choices: tuple = ()
    minimum: float | None = None
    maximum: float | None = None


def list_of(kind: type) -> tuple:
    """The key type "a list of ``kind``"."""
    return ("list", kind)


@dataclass
class Score:
    """A program's scores under one evaluation.

    Attributes
    ----------
    objectives : dict of str to float
        The evaluation's objectives by name (minimised; NaN when the program failed).
    details : dict of str to float
        Further numbers worth a history column (imitation: per-frame RMSEs; goal:
        courses reached).
    parts : list of dict
        Per clip or per course, for tables and reports.
    size : int
        Program size (nodes).
    seconds : float
        Wall time of the evaluation.
    error : str or None
        Why the program failed.
    program : dict or None
        The program as the evaluation kept it (fitted, limits set), as JSON, when it
        changed it.
    """

    objectives: dict[str, float]
    details: dict[str, float] = field(default_factory=dict)
    parts: list[dict] = field(default_factory=list)
    size: int = 0
    seconds: float = 0.0
    error: str | None = None
    program: dict | None = None

    @property
    def valid(self) -> bool:
        return self.error is None

    def to_json(self) -> dict:
        return {"objectives": self.objectives, "details": self.details, "parts": self.parts,
                "size": self.size, "seconds": self.seconds, "error": self.error, "program": self.program}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> Score:
        return cls(dict(data["objectives"]), dict(data.get("details") or {}), list(data.get("parts") or []),
                   int(data.get("size", 0)), float(data.get("seconds", 0.0)), data.get("error"),
                   data.get("program"))

    @classmethod
    def failed(cls, names: tuple[str, ...], error: str, *, size: int = 0, seconds: float = 0.0,
               details: tuple[str, ...] = (), program: dict | None = None) -> Score:
        """NaN everywhere and the reason."""
        nan = math.nan
        return cls({n: nan for n in names}, {d: nan for d in details}, [], size, seconds, error, program)


class Evaluator(Protocol):
    """What a spec builds: names its objectives and scores programs."""

    objectives: tuple[str, ...]

    def __call__(self, program: Any, *, fit: bool = False) -> Score:
        """Score ``program``; ``fit`` lets the evaluation fit it (training sets only)."""
        ...


@dataclass(frozen=True)
class EvaluationSpec:
    """The picklable description of an evaluation (subclasses add their fields).

    Class attributes
    ----------------
    kind : str
        The name in :data:`KINDS` and recipes.
    objectives : tuple of str
        Objective names, in order.
    details : tuple of str
        Extra per-evaluation numbers kept as history columns.
    table : str
        The recipe table holding the evaluation's defaults (a phase may override any
        of its keys).
    TABLE : dict of str to Key
        That table's keys.
    select : str
        The objective best.json is chosen by when the recipe does not say.
    split : str
        How executors share the work: ``units`` (the spec's clips are split over
        workers, each holding its own, and partial results combined in the parent:
        :meth:`part`, :meth:`build_shard`, :meth:`combiner`) or ``programs`` (each
        worker scores whole programs, handed out from a queue).
    """

    kind: ClassVar[str] = ""
    objectives: ClassVar[tuple[str, ...]] = ()
    details: ClassVar[tuple[str, ...]] = ()
    table: ClassVar[str] = ""
    TABLE: ClassVar[dict[str, Key]] = {}
    select: ClassVar[str] = ""
    split: ClassVar[str] = "programs"

    @property
    def units(self) -> int:
        """How many pieces (clips, courses) the evaluation is made of."""
        return 1

    def unit_weights(self) -> list[float]:
        """The relative cost of each unit (frames of each clip), for balanced splits."""
        return [1.0] * self.units

    @classmethod
    def plan(cls, values: Mapping[str, Any], recipe: Any, where: str) -> dict[str, EvaluationSpec]:
        """The specs of each set (``train``, and ``validation``/``test`` when there are) of a phase
        whose table holds ``values``; ``recipe`` gives paths (``resolve``) and the shared tables
        (``limits_dict``, ``learning``...). Errors are RecipeError naming ``where``."""
        raise NotImplementedError  # pragma: no cover - abstract

    @classmethod
    def check(cls, values: Mapping[str, Any], recipe: Any, where: str) -> None:
        """Check a phase's table when the recipe loads (files exist, values agree); RecipeError."""

    def build(self) -> Evaluator:  # pragma: no cover - abstract
        """The evaluator (reads data, opens worlds): called once in each worker."""
        raise NotImplementedError

    def describe(self) -> dict:  # pragma: no cover - abstract
        """Plain JSON of what it evaluates on (for run.json and reports)."""
        raise NotImplementedError


def spec_class(kind: str) -> type[EvaluationSpec]:
    """The spec class of an evaluation name; RecipeError naming the known ones."""
    target = KINDS.get(kind)
    if target is None:
        raise RecipeError(f"evaluation {kind!r} is not one of {', '.join(KINDS)}")
    module, name = target.split(":")
    return getattr(importlib.import_module(module), name)
