"""Imitation objectives (formula 3) and their per-frame RMSE.

F = sqrt(sum_i (f_Ri - f_Ai)^2) and Y = sqrt(sum_i (y_Ri - y_Ai)^2) over the frames
of a clip, in cm/s and deg/s, averaged over clips; both minimised. The per-frame
RMSE is reported beside, pooled over every frame of every clip
(sqrt(sum_clips F^2 / sum_clips n)): unlike F it does not grow with clip length,
and long clips weigh as many frames as they hold. An invalid evaluation scores
NaN, which the evolution ranks worst.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ClipScore", "imitation_score", "mean_scores"]


@dataclass(frozen=True)
class ClipScore:
    """Formula (3) on one clip; NaN everywhere when the program was invalid."""

    clip: str
    frames: int
    F: float
    Y: float
    rmse_forward: float
    rmse_yaw: float

    def to_json(self) -> dict:
        return {"clip": self.clip, "frames": self.frames, "F": self.F, "Y": self.Y,
                "rmse_forward": self.rmse_forward, "rmse_yaw": self.rmse_yaw}


def imitation_score(name: str, recorded_forward: np.ndarray, recorded_yaw: np.ndarray,
                    forward: np.ndarray, yaw: np.ndarray) -> ClipScore:
    """Score commands against the recorded ones (all cm/s and deg/s)."""
    n = len(recorded_forward)
    if n == 0 or not (np.isfinite(forward).all() and np.isfinite(yaw).all()):
        return ClipScore(name, n, np.nan, np.nan, np.nan, np.nan)
    df = np.asarray(recorded_forward, np.float64) - forward
    dy = np.asarray(recorded_yaw, np.float64) - yaw
    F, Y = float(np.sqrt(np.dot(df, df))), float(np.sqrt(np.dot(dy, dy)))
    return ClipScore(name, n, F, Y, F / np.sqrt(n), Y / np.sqrt(n))


def mean_scores(scores: list[ClipScore]) -> dict[str, float]:
    """F and Y averaged over clips, RMSEs pooled over frames (NaN if any clip is NaN)."""
    frames = sum(s.frames for s in scores)
    if not scores or not frames:
        return {"F": np.nan, "Y": np.nan, "rmse_forward": np.nan, "rmse_yaw": np.nan}
    return {"F": float(np.mean([s.F for s in scores])), "Y": float(np.mean([s.Y for s in scores])),
            "rmse_forward": float(np.sqrt(sum(s.F**2 for s in scores) / frames)),
            "rmse_yaw": float(np.sqrt(sum(s.Y**2 for s in scores) / frames))}
