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

import dataclasses
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from imitgp.data.camera import MAX_SIDE
from imitgp.data.format import ClipInfo
from imitgp.data.reader import Clip, Dataset
from imitgp.errors import DatasetError, ImitgpError, RecipeError
from imitgp.evaluate.batched import BatchedResult, SubtreeCache, compose, run_batched, run_programs
from imitgp.evaluate.context import clip_context, rotation_source
from imitgp.evaluate.evaluation import EvaluationSpec, Key, Score, list_of
from imitgp.evaluate.fitting import FitOptions, fit_program, terms_of
from imitgp.evaluate.objectives import ClipScore, imitation_score, mean_scores
from imitgp.program.tree import Program

__all__ = ["DETAILS", "OBJECTIVES", "TABLE", "ClipPartial", "Imitation", "ImitationCombiner", "ImitationShard",
           "ImitationSpec", "score_of"]

OBJECTIVES = ("F", "Y")
DETAILS = ("rmse_forward", "rmse_yaw")
NO_FIT = FitOptions()  # frozen: a safe shared default

TABLE: dict[str, Key] = {
    "path": Key(str, "", "The dataset file (.mcap), relative to the recipe."),
    "clips": Key(list_of(str), [], "Stored clips to use, by name or glob (empty: all)."),
    "clip_seconds": Key(float, 0.0, "Cut the chosen clips into pieces of this length, s (0: as stored).",
                        minimum=0.0, maximum=86400.0),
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
    split: ClassVar[str] = "units"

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
        if values["size"] and (len(values["size"]) != 2 or not all(1 <= v <= MAX_SIDE for v in values["size"])):
            raise RecipeError(f"{where} size must be [width, height] of 1..{MAX_SIDE} pixels, got {values['size']}")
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
        fit = FitOptions(coefficients=learning.coefficients, scaling=learning.scaling, folds=learning.folds,
                         shrinkage=learning.shrinkage)
        only_best = learning.shrinkage_on == "best" and fit.shrinkage != "none"
        cache = recipe.executor.cache_mb << 20
        common = {"path": str(path), "size": size, "rotation": values["rotation"], "limits": recipe.limits_dict}
        specs = {"train": cls(clips=split.train, fit=dataclasses.replace(fit, shrinkage="none") if only_best else fit,
                              cache_bytes=cache, **common)}
        if only_best:  # best.json is fitted once more with shrinkage, on the same clips
            specs["train_best"] = cls(clips=split.train, fit=fit, cache_bytes=cache // 4, **common)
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

    @property
    def units(self) -> int:
        return len(self.clips)

    def unit_weights(self) -> list[float]:
        return [float(max(c.frames, 1)) for c in self.clips]

    def part(self, indices) -> ImitationSpec:
        """The same evaluation on some of the clips (a worker's share)."""
        return dataclasses.replace(self, clips=tuple(self.clips[i] for i in indices))

    def build_shard(self) -> ImitationShard:
        return ImitationShard(self.load(), rotation=self.rotation, cache_bytes=self.cache_bytes)

    def combiner(self) -> ImitationCombiner:
        """The parent's half: the recorded commands of every clip, what to fit, the limits."""
        clips = self.load()
        return ImitationCombiner([c.name for c in clips], [(c.forward_cmps.copy(), c.yaw_degps.copy()) for c in clips],
                                 fit=self.fit, limits=self.limits)

    def describe(self) -> dict:
        return {"evaluation": self.kind, "dataset": self.path, "clips": [c.name for c in self.clips],
                "size": list(self.size) if self.size else None, "rotation": self.rotation,
                "fit": {"coefficients": self.fit.coefficients, "scaling": self.fit.scaling, "folds": self.fit.folds,
                        "shrinkage": self.fit.shrinkage}}


@dataclass
class ClipPartial:
    """What a shard computes for one program on one clip (no fitting, no scores yet)."""

    command: np.ndarray | None  # (T, 2): the command tree's output, before scaling
    uses_command: np.ndarray | None
    goal: tuple[np.ndarray, np.ndarray] | None
    features: dict[str, np.ndarray]
    error: str | None = None

    @classmethod
    def of(cls, run: BatchedResult | None, error: str | None = None) -> ClipPartial:
        if run is None or not run.valid:
            return cls(None, None, None, {}, error or (run.error if run is not None else "not evaluated"))
        return cls(run.command, run.uses_command, run.goal, run.features)


class ImitationShard:
    """Some clips in memory, with their contexts and a subtree cache: the part of an imitation
    evaluation that looks at frames (a worker's share when clips are split over workers).

    :meth:`partials` runs a batch of programs clip by clip, each distinct subtree once per
    clip (:func:`~imitgp.evaluate.batched.run_programs`).
    """

    def __init__(self, clips: Sequence[Clip], *, rotation: str = "auto", cache_bytes: int = 64 << 20) -> None:
        self.names = [c.name for c in clips]
        self.rotation_sources = {c.name: rotation_source(c, rotation) for c in clips}
        self.contexts = [clip_context(c, rotation) for c in clips]
        self.recorded = [(c.forward_cmps.copy(), c.yaw_degps.copy()) for c in clips]
        self.cache = SubtreeCache(cache_bytes)

    def partials(self, programs: Sequence[Program], *, terms: bool = False,
                 time_limit: float | None = None) -> list[list[ClipPartial]]:
        """``[program][clip]`` partial results; ``terms``: keep the features fitting needs.

        A program past ``time_limit`` seconds (summed over the clips so far) is given up:
        its partials are errors naming the limit.
        """
        features_of = [terms_of(p) for p in programs] if terms else None
        spent = [0.0] * len(programs)
        out: list[list[ClipPartial]] = [[] for _ in programs]
        for name, ctx in zip(self.names, self.contexts):
            late = [time_limit is not None and s > time_limit for s in spent]
            started = time.perf_counter()
            runs = run_programs(programs, ctx, cache=self.cache, clip_key=name, features_of=features_of, skip=late)
            per_program = (time.perf_counter() - started) / max(1, len(programs) - sum(late))
            for k, run in enumerate(runs):
                if late[k]:
                    out[k].append(ClipPartial.of(None, f"clip {name}: over the time limit of {time_limit:g} s"))
                    continue
                spent[k] += per_program
                partial = ClipPartial.of(run)
                if partial.error is not None:
                    partial.error = f"clip {name}: {partial.error}"
                out[k].append(partial)
        return out


class ImitationCombiner:
    """The part of an imitation evaluation that needs every clip: fitting and the scores.

    Parameters
    ----------
    names : sequence of str
        The clips, in order.
    recorded : sequence of (forward, yaw)
        Their recorded commands (cm/s, deg/s): the target, nothing else.
    fit : FitOptions
        What to fit when asked to (training clips).
    limits : mapping of output to (lo, hi), optional
        The robot's command limits; None: each program's own.
    """

    objectives = OBJECTIVES

    def __init__(self, names: Sequence[str], recorded: Sequence[tuple[np.ndarray, np.ndarray]], *,
                 fit: FitOptions = NO_FIT, limits: Mapping[str, tuple[float, float]] | None = None) -> None:
        self.names, self.recorded = list(names), list(recorded)
        self.fit = fit
        self.limits = dict(limits) if limits is not None else None

    def prepare(self, program: Program, fit: bool) -> tuple[Program, bool]:
        """The program as it is evaluated (limits set, scaling cleared to be fitted) and
        whether its features are needed."""
        if self.limits is not None:
            program = program.replace(limits=self.limits)
        if fit and self.fit.scaling:
            program = program.replace(scaling={})
        return program, fit and self.fit.coefficients

    def combine(self, program: Program, partials: Sequence[ClipPartial], *, fit: bool = False,
                seconds: float = 0.0) -> Score:
        """The Score of ``program`` (as :meth:`prepare` made it) from its partials on every clip."""
        started = time.perf_counter()
        fitting = fit and self.fit.any
        changed = fitting or (self.limits is not None)
        errors = [p.error for p in partials if p.error is not None]
        if errors:
            return Score.failed(OBJECTIVES, errors[0], size=program.size, seconds=seconds, details=DETAILS,
                                program=program.to_json() if changed else None)
        commands, held_out = [p.command for p in partials], None
        if fitting:
            fitted = fit_program(program, partials, self.recorded, self.fit)
            program, commands, held_out = fitted.program, fitted.commands, fitted.held_out
        # out-of-fold predictions are scaled already: compose them without the scaling again
        composer = program.replace(scaling={}) if held_out is not None and self.fit.scaling else program
        scores: list[ClipScore] = []
        for k, (name, part, (forward, yaw)) in enumerate(zip(self.names, partials, self.recorded)):
            command = held_out[k] if held_out is not None else commands[k]
            final_forward, final_yaw = compose(composer, command, part.uses_command, part.goal)
            if not (np.isfinite(final_forward).all() and np.isfinite(final_yaw).all()):
                return Score.failed(OBJECTIVES, f"clip {name}: command: non-finite value after scaling",
                                    size=program.size, seconds=seconds, details=DETAILS,
                                    program=program.to_json() if changed else None)
            scores.append(imitation_score(name, forward, yaw, final_forward, final_yaw))
        return score_of(scores, size=program.size, seconds=seconds + time.perf_counter() - started,
                        program=program.to_json() if changed else None)


class Imitation:
    """Score programs against recorded commands on a fixed set of clips (shard and combiner
    in one process).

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
        Budget of the subtree cache (scalars, features, images and flows seen before).
    """

    objectives = OBJECTIVES

    def __init__(self, clips: Sequence[Clip], *, rotation: str = "auto", fit: FitOptions = NO_FIT,
                 limits: Mapping[str, tuple[float, float]] | None = None, cache_bytes: int = 64 << 20) -> None:
        if not clips:
            raise ValueError("an imitation evaluation needs at least one clip")
        self.shard = ImitationShard(clips, rotation=rotation, cache_bytes=cache_bytes)
        self.combiner = ImitationCombiner(self.shard.names, self.shard.recorded, fit=fit, limits=limits)
        self.names = self.shard.names

    @property
    def cache(self) -> SubtreeCache:
        return self.shard.cache

    @property
    def rotation(self) -> str:
        """The rotation source used, or ``mixed`` when clips differ (some without odometry)."""
        used = set(self.shard.rotation_sources.values())
        return used.pop() if len(used) == 1 else "mixed"

    def __call__(self, program: Program, *, fit: bool = False) -> Score:
        return self.many([program], fit=fit)[0]

    def many(self, programs: Sequence[Program], *, fit: bool = False, time_limit: float | None = None) -> list[Score]:
        """Score a batch, each distinct subtree computed once per clip."""
        started = time.perf_counter()
        prepared = [self.combiner.prepare(p, fit) for p in programs]
        partials = self.shard.partials([p for p, _ in prepared], terms=any(t for _, t in prepared),
                                       time_limit=time_limit)
        share = (time.perf_counter() - started) / max(len(programs), 1)
        return [self.combiner.combine(p, mine, fit=fit, seconds=share) for (p, _), mine in zip(prepared, partials)]

    def commands(self, program: Program) -> list[tuple[np.ndarray, np.ndarray]]:
        """The program's (forward, yaw) on every clip as evaluated (NaN where invalid)."""
        if self.combiner.limits is not None:
            program = program.replace(limits=self.combiner.limits)
        return [(run.forward, run.yaw) for run in (run_batched(program, ctx, cache=self.cache, clip_key=name)
                                                   for name, ctx in zip(self.names, self.shard.contexts))]


def score_of(scores: Sequence[ClipScore], *, size: int = 0, seconds: float = 0.0,
             program: dict | None = None) -> Score:
    """The Score of per-clip results: F, Y averaged over clips, RMSEs pooled over frames."""
    means = mean_scores(list(scores))
    return Score({"F": means["F"], "Y": means["Y"]},
                 {"rmse_forward": means["rmse_forward"], "rmse_yaw": means["rmse_yaw"]},
                 [s.to_json() for s in scores], size, seconds, None, program)
