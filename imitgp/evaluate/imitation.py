"""Imitation: a program's errors against recorded driving over a set of clips (sec. 4.2).

The objectives are F and Y of formula (3), in cm/s and deg/s, averaged over the
clips; the per-frame RMSEs, pooled over frames, are details beside them.

An :class:`Imitation` evaluator holds the clips in memory (frames as float32,
recorded commands in cm/s and deg/s, the rotation of every frame from a leak-free
source: :mod:`imitgp.evaluate.context`) and a subtree cache; calling it with a
program gives a :class:`~imitgp.evaluate.evaluation.Score`, with NaN objectives and
the reason when the program is invalid.

On training clips it may also fit the program (``fit``, see
:mod:`imitgp.evaluate.fitting`): the scores are then those of the fitted program,
which the score returns (``Score.program``) for evolution to keep. The recorded
commands enter only as the target. Commands are clipped to the evaluation's
``limits`` (the robot's), which the returned program records.

:class:`ImitationSpec` is the picklable description executors hand to workers: a
dataset, the time ranges of its clips, a frame size, the rotation source, what to
fit and the limits.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from imitgp.data.format import ClipInfo
from imitgp.data.reader import Clip, Dataset
from imitgp.errors import DatasetError, ImitgpError, RecipeError
from imitgp.evaluate.batched import BatchedResult, SubtreeCache, compose, run_batched
from imitgp.evaluate.context import clip_context, rotation_source
from imitgp.evaluate.evaluation import EvaluationSpec, Key, Score, list_of
from imitgp.evaluate.fitting import FitOptions, fit_program, terms_of
from imitgp.evaluate.objectives import ClipScore, imitation_score, mean_scores
from imitgp.program.tree import Program

__all__ = ["DETAILS", "OBJECTIVES", "TABLE", "Imitation", "ImitationSpec"]

OBJECTIVES = ("F", "Y")
DETAILS = ("rmse_forward", "rmse_yaw")
NO_FIT = FitOptions()  # frozen: a safe shared default

TABLE: dict[str, Key] = {
    "path": Key(str, "", "The dataset file (.mcap), relative to the recipe."),
    "clips": Key(list_of(str), [], "Stored clips to use, by name or glob (empty: all)."),
    "clip_seconds": Key(float, 0.0, "Cut the chosen clips into pieces of this length, s (0: as stored).",
                        minimum=0.0),
    "test_clips": Key(list_of(str), [], "Clips (or pieces) kept for the final test, scored once at the "
                                        "end: names, globs (seg-002/*) or time ranges \"START:END\" in s."),
    "validation": Key(float, 0.0, "Fraction of the remaining clips held out for validation (evenly "
                                  "spread).", minimum=0.0),
    "validation_clips": Key(list_of(str), [], "Explicit validation clips (names, globs or time ranges; "
                                              "instead of a fraction)."),
    "size": Key(list_of(int), [], "Resize frames to [width, height] (empty: as stored)."),
    "rotation": Key(str, "auto", "Rotation that optical flow is de-rotated by: odometry, visual (from "
                                 "the images), none, or auto (odometry when recorded, else visual). "
                                 "Never the recorded commands.",
                    choices=("auto", "odometry", "visual", "none")),
    "test_world": Key(str, "", "Also drive best.json, once at the end, in this simulated world (closed loop: "
                               "G, C, goal reached per course), e.g. corridor for the paper's sec. 6.2."),
    "test_courses": Key(list_of(str), [], "The courses of test_world to drive (empty: all of them)."),
}
"""The recipe's ``[dataset]`` table (an imitation phase may override any key)."""


@dataclass(frozen=True)
class ImitationSpec(EvaluationSpec):
    """Imitation on some clips of a dataset (what a worker needs to build the evaluator).

    Attributes
    ----------
    path : str
        The dataset file.
    clips : tuple of ClipInfo
        The clips (or cut pieces), as time ranges of the file.
    size : (width, height) or None
        Resize frames to this.
    rotation : str
        The rotation source for flow de-rotation.
    fit : FitOptions
        What is fitted when the evaluator is called with ``fit=True``.
    limits : dict of output to (lo, hi), optional
        The robot's command limits (cm/s, deg/s).
    cache_bytes : int
        Subtree cache budget of the evaluator.
    """

    kind: ClassVar[str] = "imitation"
    objectives: ClassVar[tuple[str, ...]] = OBJECTIVES
    details: ClassVar[tuple[str, ...]] = DETAILS
    table: ClassVar[str] = "dataset"
    TABLE: ClassVar[dict] = TABLE
    select: ClassVar[str] = "Y"

    path: str = ""
    clips: tuple[ClipInfo, ...] = ()
    size: tuple[int, int] | None = None
    rotation: str = "auto"
    fit: FitOptions = field(default_factory=FitOptions)
    limits: dict | None = None
    cache_bytes: int = 64 << 20

    @classmethod
    def check(cls, values, recipe, where: str) -> None:
        if not values["path"]:
            raise RecipeError(f"{where} path is required (the dataset to imitate)")
        dataset = recipe.resolve(values["path"])
        if not dataset.is_file():
            raise RecipeError(f"{where} path: {dataset} does not exist")
        if values["size"] and len(values["size"]) != 2:
            raise RecipeError(f"{where} size must be [width, height], got {values['size']}")
        if not 0.0 <= values["validation"] < 1.0:
            raise RecipeError(f"{where} validation must be a fraction in [0, 1), got {values['validation']}")
        if values["validation"] and values["validation_clips"]:
            raise RecipeError(f"{where} give validation (a fraction) or validation_clips, not both")

    @classmethod
    def plan(cls, values, recipe, where: str) -> dict[str, ImitationSpec]:
        from imitgp.data.select import split_clips

        path = recipe.resolve(values["path"])
        size = tuple(values["size"]) if values["size"] else None
        try:
            with Dataset.open(path) as ds:
                split = split_clips(ds, clips=values["clips"], clip_seconds=values["clip_seconds"],
                                    test=values["test_clips"], validation=values["validation_clips"],
                                    validation_fraction=values["validation"])
        except DatasetError as error:
            raise RecipeError(f"{where} {error}") from None
        learning = recipe.learning
        fit = FitOptions(coefficients=learning.coefficients, scaling=learning.scaling, folds=learning.folds)
        cache = recipe.executor.cache_mb << 20
        common = {"path": str(path), "size": size, "rotation": values["rotation"], "limits": recipe.limits_dict}
        specs = {"train": cls(clips=split.train, fit=fit, cache_bytes=cache, **common)}
        for which in ("validation", "test"):
            if getattr(split, which):
                specs[which] = cls(clips=getattr(split, which), cache_bytes=cache // 4, **common)
        return specs

    def first_clip(self) -> Clip:
        """The first clip (its camera is the program's; it tells the rotation source)."""
        with Dataset.open(self.path) as ds:
            return ds.clip(self.clips[0], size=self.size)

    def rotation_used(self) -> str:
        """The rotation source of the first clip (``auto`` resolved); RecipeError if impossible."""
        try:
            return rotation_source(self.first_clip(), self.rotation)
        except ImitgpError as error:
            raise RecipeError(f"rotation: {error}") from None

    def load(self) -> list[Clip]:
        """Read the clips."""
        with Dataset.open(self.path) as ds:
            return [ds.clip(info, size=self.size) for info in self.clips]

    def build(self) -> Imitation:
        return Imitation(self.load(), rotation=self.rotation, fit=self.fit, limits=self.limits,
                         cache_bytes=self.cache_bytes)

    def describe(self) -> dict:
        return {"evaluation": self.kind, "dataset": self.path, "clips": [c.name for c in self.clips],
                "size": list(self.size) if self.size else None, "rotation": self.rotation,
                "fit": {"coefficients": self.fit.coefficients, "scaling": self.fit.scaling, "folds": self.fit.folds}}


class Imitation:
    """Score programs against recorded commands on a fixed set of clips.

    Parameters
    ----------
    clips : sequence of Clip
    rotation : {'auto', 'odometry', 'visual', 'none'}
        Where flow de-rotation takes the rotation from (never the recorded commands).
    fit : FitOptions
        What to fit on these clips when called with ``fit=True`` (training clips).
    limits : mapping of output to (lo, hi), optional
        The robot's command limits, cm/s and deg/s; None: each program's own.
    cache_bytes : int
        Budget of the subtree cache (scalar series and features of subtrees seen before).
    """

    objectives = OBJECTIVES

    def __init__(self, clips: Sequence[Clip], *, rotation: str = "auto", fit: FitOptions = NO_FIT,
                 limits: Mapping[str, tuple[float, float]] | None = None, cache_bytes: int = 64 << 20) -> None:
        if not clips:
            raise ValueError("an imitation evaluation needs at least one clip")
        self.names = [c.name for c in clips]
        self.rotation_sources = {c.name: rotation_source(c, rotation) for c in clips}
        self.contexts = [clip_context(c, rotation) for c in clips]
        self.recorded = [(c.forward_cmps.copy(), c.yaw_degps.copy()) for c in clips]
        self.fit = fit
        self.limits = dict(limits) if limits is not None else None
        self.cache = SubtreeCache(cache_bytes)

    @property
    def rotation(self) -> str:
        """The rotation source used, or ``mixed`` when clips differ (some without odometry)."""
        used = set(self.rotation_sources.values())
        return used.pop() if len(used) == 1 else "mixed"

    def __call__(self, program: Program, *, fit: bool = False) -> Score:
        t0 = time.perf_counter()
        changed = self.limits is not None and dict(program.limits) != self.limits
        if self.limits is not None:
            program = program.replace(limits=self.limits)
        local: list[dict] = [{} for _ in self.names]  # scalar results kept between the runs below
        fitting = fit and self.fit.any
        if fitting:
            program = program.replace(scaling={}) if self.fit.scaling else program
            changed = True
        runs, error = self._runs(program, local, terms_of(program) if fitting and self.fit.coefficients else ())
        held_out = None
        if error is None and fitting:
            fitted = fit_program(program, runs, self.recorded, self.fit)
            program, held_out = fitted.program, fitted.held_out
            if fitted.refit:
                runs, error = self._runs(program, local)
        scores: list[ClipScore] = []
        if error is None:
            # out-of-fold predictions are scaled already: compose them without the scaling again
            composer = program.replace(scaling={}) if held_out is not None and self.fit.scaling else program
            for k, (name, ctx, run, (forward, yaw)) in enumerate(zip(self.names, self.contexts, runs,
                                                                       self.recorded)):
                command = held_out[k] if held_out is not None else run.command
                final_forward, final_yaw = compose(composer, command, run.uses_command, ctx)
                if not (np.isfinite(final_forward).all() and np.isfinite(final_yaw).all()):
                    error = f"clip {name}: command: non-finite value after scaling"
                    break
                scores.append(imitation_score(name, forward, yaw, final_forward, final_yaw))
        record = program.to_json() if changed else None
        seconds = time.perf_counter() - t0
        if error is not None:
            return Score.failed(OBJECTIVES, error, size=program.size, seconds=seconds, details=DETAILS,
                                program=record)
        return score_of(scores, size=program.size, seconds=seconds, program=record)

    def commands(self, program: Program) -> list[tuple[np.ndarray, np.ndarray]]:
        """The program's (forward, yaw) on every clip as evaluated (NaN where invalid)."""
        if self.limits is not None:
            program = program.replace(limits=self.limits)
        out = []
        for name, ctx in zip(self.names, self.contexts):
            run = run_batched(program, ctx, cache=self.cache, clip_key=name)
            out.append((run.forward, run.yaw))
        return out

    def _runs(self, program: Program, local: list[dict], features_of: tuple = ()) -> tuple[list[BatchedResult], str | None]:
        runs = []
        for name, ctx, mine in zip(self.names, self.contexts, local):
            result = run_batched(program, ctx, cache=self.cache, clip_key=name, local=mine, features_of=features_of)
            if not result.valid:
                return runs, f"clip {name}: {result.error}"
            runs.append(result)
        return runs, None


def score_of(scores: Sequence[ClipScore], *, size: int = 0, seconds: float = 0.0,
             program: dict | None = None) -> Score:
    """The Score of per-clip results: F, Y averaged over clips, RMSEs pooled over frames."""
    means = mean_scores(list(scores))
    return Score({"F": means["F"], "Y": means["Y"]},
                 {"rmse_forward": means["rmse_forward"], "rmse_yaw": means["rmse_yaw"]},
                 [s.to_json() for s in scores], size, seconds, None, program)
