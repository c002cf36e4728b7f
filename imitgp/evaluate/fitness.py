"""Imitation fitness: a program's objectives over a set of clips.

An :class:`ImitationFitness` holds the clips in memory (frames as float32, recorded
commands in cm/s and deg/s) and a subtree cache; calling it with a program gives an
:class:`Evaluation`: F and Y averaged over the clips (formula 3), per-clip scores,
and the size, or NaN objectives and the reason when the program is invalid.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field

from imitgp.data.reader import Clip
from imitgp.evaluate.batched import SubtreeCache, run_batched
from imitgp.evaluate.context import clip_context
from imitgp.evaluate.objectives import ClipScore, imitation_score, mean_scores
from imitgp.program.tree import Program

__all__ = ["Evaluation", "ImitationFitness"]


@dataclass
class Evaluation:
    """A program's scores on a clip set (objectives minimised, NaN = failed)."""

    F: float
    Y: float
    rmse_forward: float
    rmse_yaw: float
    size: int
    seconds: float
    clips: list[ClipScore] = field(default_factory=list)
    error: str | None = None

    @property
    def valid(self) -> bool:
        return self.error is None

    def to_json(self) -> dict:
        return {"F": self.F, "Y": self.Y, "rmse_forward": self.rmse_forward, "rmse_yaw": self.rmse_yaw,
                "size": self.size, "seconds": self.seconds, "error": self.error,
                "clips": [c.to_json() for c in self.clips]}

    @classmethod
    def from_json(cls, data: dict) -> Evaluation:
        clips = [ClipScore(**c) for c in data.get("clips", [])]
        return cls(data["F"], data["Y"], data["rmse_forward"], data["rmse_yaw"], data["size"],
                   data["seconds"], clips, data.get("error"))


class ImitationFitness:
    """Score programs against recorded commands on a fixed set of clips.

    Parameters
    ----------
    clips : sequence of Clip
    cache_bytes : int
        Budget of the subtree cache (scalar series of subtrees seen before).
    """

    def __init__(self, clips: Sequence[Clip], *, cache_bytes: int = 64 << 20) -> None:
        if not clips:
            raise ValueError("an imitation fitness needs at least one clip")
        self.names = [c.name for c in clips]
        self.contexts = [clip_context(c) for c in clips]
        self.recorded = [(c.forward_cmps.copy(), c.yaw_degps.copy()) for c in clips]
        self.cache = SubtreeCache(cache_bytes)

    def __call__(self, program: Program) -> Evaluation:
        t0 = time.perf_counter()
        scores: list[ClipScore] = []
        error = None
        for name, ctx, (forward, yaw) in zip(self.names, self.contexts, self.recorded):
            result = run_batched(program, ctx, cache=self.cache, clip_key=name)
            if not result.valid:
                error = f"clip {name}: {result.error}"
                break
            scores.append(imitation_score(name, forward, yaw, result.forward, result.yaw))
        if error is not None:
            nan = float("nan")
            return Evaluation(nan, nan, nan, nan, program.size, time.perf_counter() - t0, [], error)
        means = mean_scores(scores)
        return Evaluation(means["F"], means["Y"], means["rmse_forward"], means["rmse_yaw"], program.size,
                          time.perf_counter() - t0, scores)
