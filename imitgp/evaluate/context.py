"""The frame context of a clip: images as float32, time steps, rotations, target.

Rotation between frames (for flow de-rotation) comes from one of these sources,
named in recipes, ``imitgp eval --rotation`` and run records:

``odometry``
    the heading change measured by ``/odom`` (the clip must have it);
``visual``
    estimated from the images themselves (:func:`imitgp.vision.rotation.estimate_yaw`);
``none``
    no de-rotation;
``auto`` (the default)
    odometry when the clip has it, else visual.

Never the recorded commands: they are the imitation target, and the previous
command is the driver's own steering (a leaked answer; DESIGN.md "Objectives").
The rotation is 0 on the first frame. Without odometry and goal the target
terminals read 0.
"""

from __future__ import annotations

import numpy as np

from imitgp.data.reader import Clip
from imitgp.errors import EvaluationError
from imitgp.registry import FrameContext
from imitgp.vision.rotation import clip_yaw

__all__ = ["ROTATION_SOURCES", "clip_context", "rotation_source", "rotations"]

ROTATION_SOURCES = ("auto", "odometry", "visual", "none")


def _has_odometry(clip: Clip) -> bool:
    return clip.pose is not None and bool(np.isfinite(clip.pose[:, 2]).all())


def rotation_source(clip: Clip, asked: str = "auto") -> str:
    """The source actually used for ``clip`` when ``asked`` (``auto`` resolved)."""
    if asked not in ROTATION_SOURCES:
        raise EvaluationError(f"rotation source {asked!r} is not one of {', '.join(ROTATION_SOURCES)}")
    if asked == "auto":
        return "odometry" if _has_odometry(clip) else "visual"
    if asked == "odometry" and not _has_odometry(clip):
        raise EvaluationError(f"clip {clip.name!r} has no odometry (/odom) to de-rotate flow with; "
                              "use rotation 'visual' or 'auto'")
    return asked


def rotations(clip: Clip, source: str = "auto") -> np.ndarray:
    """Heading change (rad, left positive) from each frame's predecessor to it; 0 first."""
    used = rotation_source(clip, source)
    out = np.zeros(len(clip))
    if len(clip) < 2 or used == "none":
        return out
    if used == "odometry":
        step = np.diff(clip.pose[:, 2])
        out[1:] = (step + np.pi) % (2 * np.pi) - np.pi
        return out
    return clip_yaw(clip.frames, clip.camera.k)


def clip_context(clip: Clip, rotation: str = "auto") -> FrameContext:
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
        rotation=rotations(clip, rotation),
        target_distance=distance,
        target_direction=direction,
        camera_k=clip.camera.k,
        size=(clip.camera.width, clip.camera.height),
    )
