"""The frame context of a clip: images as float32, time steps, rotations, target.

Rotation between frames (for flow de-rotation) comes from odometry when the clip
has it, else from the previous frame's recorded yaw command times the time step;
it is 0 on the first frame. Without odometry and goal the target terminals read 0.
"""

from __future__ import annotations

import numpy as np

from imitgp.data.reader import Clip
from imitgp.vision.registry import FrameContext

__all__ = ["clip_context", "rotations"]


def rotations(clip: Clip) -> np.ndarray:
    """Heading change (rad, left positive) from each frame's predecessor to it; 0 first."""
    out = np.zeros(len(clip))
    if len(clip) < 2:
        return out
    if clip.pose is not None and np.isfinite(clip.pose[:, 2]).all():
        step = np.diff(clip.pose[:, 2])
        out[1:] = (step + np.pi) % (2 * np.pi) - np.pi
    else:
        out[1:] = np.radians(clip.yaw_degps[:-1]) * clip.dt_s[1:]
    return out


def clip_context(clip: Clip) -> FrameContext:
    """The whole-clip context the batched interpreter runs on."""
    count = len(clip)
    target = clip.target()
    if target is None:
        distance, direction = np.zeros(count), np.zeros(count)
    else:
        distance, direction = (np.nan_to_num(v, nan=0.0) for v in target)
    frames = [frame.astype(np.float32) for frame in clip.frames]
    return FrameContext(
        image=frames,
        dt=clip.dt_s.astype(np.float64),
        rotation=rotations(clip),
        target_distance=distance,
        target_direction=direction,
        camera_k=clip.camera.k,
        size=(clip.camera.width, clip.camera.height),
    )
