"""Imitation fitness: a program's objectives over a set of clips.

An :class:`ImitationFitness` holds the clips in memory (frames as float32, recorded
commands in cm/s and deg/s, the rotation of every frame from a leak-free source:
:mod:`imitgp.evaluate.context`) and a subtree cache; calling it with a program
gives an :class:`Evaluation`: F and Y averaged over the clips (formula 3), RMSEs
pooled over frames, per-clip scores and the size, or NaN objectives and the
reason when the program is invalid.

On training clips it may also fit the program (``fit``, see
:mod:`imitgp.evaluate.fitting`): the scores are then those of the fitted program,
which the evaluation returns (:attr:`Evaluation.program`) for evolution to keep.
The recorded commands enter only as the target. Commands are clipped to the
evaluation's ``limits`` (the robot's), which the returned program records.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from imitgp.data.reader import Clip
from imitgp.evaluate.batched import BatchedResult, SubtreeCache, compose, run_batched
from imitgp.evaluate.context import clip_context, rotation_source
from imitgp.evaluate.fitting import FitOptions, fit_program, terms_of
from imitgp.evaluate.objectives import ClipScore, imitation_score, mean_scores
from imitgp.program.tree import Program

__all__ = ["Evaluation", "ImitationFitness"]

NO_FIT = FitOptions()  # frozen: a safe shared default


@dataclass
class Evaluation:
    """A program's scores on a clip set (objectives minimised, NaN = failed).

    ``program`` is the evaluated program as JSON when the evaluation changed it
    (fitted coefficients or scaling, limits set), else None.
    """

    F: float
    Y: float
    rmse_forward: float
    rmse_yaw: float
    size: int
    seconds: float
    clips: list[ClipScore] = field(default_factory=list)
    error: str | None = None
    program: dict | None = None

    @property
    def valid(self) -> bool:
        return self.error is None

    def to_json(self) -> dict:
        return {"F": self.F, "Y": self.Y, "rmse_forward": self.rmse_forward, "rmse_yaw": self.rmse_yaw,
                "size": self.size, "seconds": self.seconds, "error": self.error,
                "clips": [c.to_json() for c in self.clips], "program": self.program}

    @classmethod
    def from_json(cls, data: dict) -> Evaluation:
        clips = [ClipScore(**c) for c in data.get("clips", [])]
        return cls(data["F"], data["Y"], data["rmse_forward"], data["rmse_yaw"], data["size"],
                   data["seconds"], clips, data.get("error"), data.get("program"))


class ImitationFitness:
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

    def __init__(self, clips: Sequence[Clip], *, rotation: str = "auto", fit: FitOptions = NO_FIT,
                 limits: Mapping[str, tuple[float, float]] | None = None, cache_bytes: int = 64 << 20) -> None:
        if not clips:
            raise ValueError("an imitation fitness needs at least one clip")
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

    def __call__(self, program: Program, *, fit: bool = False) -> Evaluation:
        t0 = time.perf_counter()
        changed = self.limits is not None and dict(program.limits) != self.limits
        if self.limits is not None:
            program = program.replace(limits=self.limits)
        local: list[dict] = [{} for _ in self.names]  # scalar results kept between the runs below
        if fit and self.fit.any:
            program = program.replace(scaling={}) if self.fit.scaling else program
            changed = True
        fitting = fit and self.fit.any
        runs, error = self._runs(program, local, terms_of(program) if fitting and self.fit.coefficients else ())
        held_out = None
        if error is None and fitting:
            fitted = fit_program(program, runs, self.recorded, self.fit)
            program, held_out = fitted.program, fitted.held_out
            if fitted.refit:
                runs, error = self._runs(program, local)
        scores: list[ClipScore] = []
        if error is None:
            # out-of-fold predictions are already scaled: compose them without the scaling again
            composer = program.replace(scaling={}) if held_out is not None and self.fit.scaling else program
            for k, (name, ctx, run, (forward, yaw)) in enumerate(zip(self.names, self.contexts, runs,
                                                                       self.recorded)):
                command = held_out[k] if held_out is not None else run.command
                final_forward, final_yaw = compose(composer if held_out is not None else program, command,
                                                   run.uses_command, ctx)
                if not (np.isfinite(final_forward).all() and np.isfinite(final_yaw).all()):
                    error = f"clip {name}: command: non-finite value after scaling"
                    break
                scores.append(imitation_score(name, forward, yaw, final_forward, final_yaw))
        record = program.to_json() if changed else None
        seconds = time.perf_counter() - t0
        if error is not None:
            nan = float("nan")
            return Evaluation(nan, nan, nan, nan, program.size, seconds, [], error, record)
        means = mean_scores(scores)
        return Evaluation(means["F"], means["Y"], means["rmse_forward"], means["rmse_yaw"], program.size,
                          seconds, scores, None, record)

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
