"""The trivial answers every evolved score is shown beside.

Both are fitted on the same training clips as the evolution and scored on the
same validation or test clips, in the same units and with the same objectives
(formula 3 per clip, RMSE pooled over frames, commands clipped to the same
limits):

``constant``
    the training means of forward and yaw speed: what a program that ignores the
    camera can reach at best;
``ridge``
    behaviour cloning by ridge regression on downsampled gray pixels (area
    averaging to ``size``, 16 pixels wide by default; pixels standardised on the
    training frames), the penalty chosen from :data:`RIDGE_PENALTIES` by
    cross-validation over training clips (leave one clip out, at most
    :data:`FOLDS` folds; contiguous blocks of frames when there are fewer than
    three clips). A linear policy on raw pixels: a strong, unreadable reference.

A user sees at once whether evolution beat them (``imitgp evolve``'s summary,
``imitgp eval``, ``imitgp report``, ``run.json``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from imitgp.data.reader import Clip
from imitgp.evaluate.objectives import ClipScore, imitation_score, mean_scores

__all__ = ["FOLDS", "RIDGE_PENALTIES", "RIDGE_WIDTH", "Baselines", "fit_baselines", "ridge_size"]

RIDGE_WIDTH = 16
RIDGE_PENALTIES = (0.1, 1.0, 10.0, 100.0, 1000.0)
FOLDS = 10


def ridge_size(width: int, height: int, ridge_width: int = RIDGE_WIDTH) -> tuple[int, int]:
    """The downsampled size for frames of ``width`` x ``height`` (aspect kept)."""
    w = min(ridge_width, width)
    return w, max(1, round(height * w / width))


def _pixels(clip: Clip, size: tuple[int, int]) -> np.ndarray:
    return np.stack([cv2.resize(f, size, interpolation=cv2.INTER_AREA).ravel() for f in clip.frames]
                    ).astype(np.float64) / 255.0


class _Ridge:
    """Ridge regression of both commands on standardised features."""

    def __init__(self, x: np.ndarray, y: np.ndarray, penalty: float) -> None:
        self.mean, spread = x.mean(axis=0), x.std(axis=0)
        self.spread = np.where(spread > 1e-9, spread, 1.0)
        z = (x - self.mean) / self.spread
        self.offset = y.mean(axis=0)
        self.weights = np.linalg.solve(z.T @ z + penalty * np.eye(z.shape[1]), z.T @ (y - self.offset))

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return ((x - self.mean) / self.spread) @ self.weights + self.offset


def _folds(lengths: Sequence[int]) -> list[np.ndarray]:
    """Frame indices of each validation fold: whole clips, or blocks when clips are few."""
    total = int(sum(lengths))
    if len(lengths) >= 3:
        starts = np.cumsum([0, *lengths])
        groups = np.array_split(np.arange(len(lengths)), min(FOLDS, len(lengths)))
        return [np.concatenate([np.arange(starts[c], starts[c + 1]) for c in group]) for group in groups]
    return [block for block in np.array_split(np.arange(total), 5) if len(block)]


def _choose_penalty(x: np.ndarray, y: np.ndarray, lengths: Sequence[int]) -> float:
    folds = _folds(lengths)
    if len(folds) < 2:
        return RIDGE_PENALTIES[len(RIDGE_PENALTIES) // 2]
    errors = []
    for penalty in RIDGE_PENALTIES:
        error = 0.0
        for held in folds:
            keep = np.ones(len(x), bool)
            keep[held] = False
            model = _Ridge(x[keep], y[keep], penalty)
            # both outputs in their own scale: yaw's error dominates in deg/s, as in Y
            error += float(np.sum((model(x[held]) - y[held]) ** 2))
        errors.append(error)
    return RIDGE_PENALTIES[int(np.argmin(errors))]


@dataclass(frozen=True)
class Baselines:
    """The constant predictor and ridge BC, fitted on training clips."""

    constant: tuple[float, float]
    ridge: _Ridge
    size: tuple[int, int]
    penalty: float
    limits: Mapping[str, tuple[float, float]] | None = None

    def predictions(self, clip: Clip) -> dict[str, np.ndarray]:
        """(T, 2) commands of each baseline on a clip, clipped to the limits."""
        constant = np.tile(np.asarray(self.constant, np.float64), (len(clip), 1))
        out = {"constant": constant, "ridge": self.ridge(_pixels(clip, self.size))}
        if self.limits:
            for values in out.values():
                for column, name in enumerate(("forward", "yaw")):
                    if name in self.limits:
                        np.clip(values[:, column], *self.limits[name], out=values[:, column])
        return out

    def scores(self, clips: Sequence[Clip]) -> dict[str, dict]:
        """Per baseline: F, Y (formula 3, mean over clips) and pooled RMSEs on ``clips``."""
        per: dict[str, list[ClipScore]] = {"constant": [], "ridge": []}
        for clip in clips:
            for name, values in self.predictions(clip).items():
                per[name].append(imitation_score(clip.name, clip.forward_cmps, clip.yaw_degps,
                                                 values[:, 0], values[:, 1]))
        return {name: mean_scores(scores) for name, scores in per.items()}

    def describe(self) -> dict:
        """What was fitted, for run.json and reports."""
        return {"constant": {"forward_cmps": self.constant[0], "yaw_degps": self.constant[1]},
                "ridge": {"pixels": list(self.size), "penalty": self.penalty}}


def fit_baselines(clips: Sequence[Clip], *, ridge_width: int = RIDGE_WIDTH,
                  limits: Mapping[str, tuple[float, float]] | None = None) -> Baselines:
    """Fit both baselines on training clips (all of one frame size)."""
    if not clips:
        raise ValueError("baselines need at least one training clip")
    height, width = clips[0].frames.shape[1:]
    size = ridge_size(width, height, ridge_width)
    x = np.vstack([_pixels(c, size) for c in clips])
    y = np.column_stack([np.concatenate([c.forward_cmps for c in clips]),
                         np.concatenate([c.yaw_degps for c in clips])]).astype(np.float64)
    penalty = _choose_penalty(x, y, [len(c) for c in clips])
    constant = (float(y[:, 0].mean()), float(y[:, 1].mean()))
    return Baselines(constant, _Ridge(x, y, penalty), size, penalty, dict(limits) if limits else None)
