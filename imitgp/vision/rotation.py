"""The robot's rotation between two frames, estimated from the images alone.

Optical flow primitives first remove the camera's rotation (sec. 3.2). The
rotation must come from a source a robot also has when it runs the controller:
measured odometry, or the images themselves. It must never come from the
recorded commands: the previous command is the driver's own steering one frame
earlier (lag-1 autocorrelation ~0.9), so de-rotating by it hands a program the
answer it is scored against (causal confusion, de Haan et al. 2019).

:func:`estimate_yaw` reprojects both frames onto a cylinder around the camera's
vertical axis, where a pure yaw is a pure horizontal shift of ``yaw`` radians for
every column, and measures that shift by phase correlation (Hanning window, at
most :data:`WORKING_WIDTH` pixels wide). Forward motion makes a flow symmetric
about the centre, which moves the correlation peak little. It costs about
0.2-0.3 ms per frame pair and is the same for every program, so fitness computes
it once per clip (:func:`clip_yaw`); the streaming controller calls
:func:`estimate_yaw` on the frames it is given, with the same result.
Accuracy on the simulator, where the true rotation is known: ``docs/learning.md``.
"""

from __future__ import annotations

import functools
import math

import cv2
import numpy as np

__all__ = ["WORKING_WIDTH", "clip_yaw", "estimate_yaw"]

WORKING_WIDTH = 160
"""Images wider than this are reduced to it (area averaging) before the estimate."""


def _working_size(width: int, height: int) -> tuple[int, int]:
    if width <= WORKING_WIDTH:
        return width, height
    return WORKING_WIDTH, max(1, round(height * WORKING_WIDTH / width))


@functools.lru_cache(maxsize=32)
def _cylinder(width: int, height: int, fx: float, cx: float, cy: float):
    """Remap tables of the cylindrical view of an image and the angle per column (rad)."""
    half = math.atan2(width / 2.0, fx)
    angles = np.linspace(-half, half, width)
    step = float(angles[1] - angles[0]) if width > 1 else 2 * half
    map_x = np.broadcast_to(cx + fx * np.tan(angles), (height, width)).astype(np.float32)
    rows = np.arange(height, dtype=np.float64)[:, None]
    # a ray at angle a meets the image plane 1 / cos(a) farther out: rows spread with it
    map_y = (cy + (rows - cy) / np.cos(angles)[None, :]).astype(np.float32)
    window = cv2.createHanningWindow((width, height), cv2.CV_32F) if min(width, height) > 1 else None
    for table in (map_x, map_y):
        table.setflags(write=False)
    return map_x, map_y, step, window


def _prepared(image: np.ndarray, size: tuple[int, int], maps) -> np.ndarray:
    frame = np.asarray(image, np.float32)
    if (frame.shape[1], frame.shape[0]) != size:
        frame = cv2.resize(frame, size, interpolation=cv2.INTER_AREA)
    map_x, map_y, _, _ = maps
    return cv2.remap(frame, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def estimate_yaw(previous: np.ndarray, current: np.ndarray, *, k: np.ndarray) -> float:
    """The heading change from ``previous`` to ``current``, rad, left (CCW) positive.

    Parameters
    ----------
    previous, current : float32 or uint8 [H, W]
        Consecutive gray frames of the same size.
    k : float[3, 3]
        Intrinsics of frames of that size.

    Returns
    -------
    float
        The estimated yaw; 0 for images too small to tell (under 4 pixels wide or
        tall) or without texture. When the robot turns left, scene content moves
        right in the image, so a rightward shift gives a positive yaw.
    """
    height, width = np.shape(current)[:2]
    if np.shape(previous)[:2] != (height, width):
        raise ValueError(f"frames differ in size: {np.shape(previous)[:2]} and {(height, width)}")
    if width < 4 or height < 4:
        return 0.0
    if np.ptp(previous) == 0 or np.ptp(current) == 0:
        return 0.0  # no texture: phase correlation would give round-off (3e-10 on some CPUs), not a shift
    size = _working_size(width, height)
    sx, sy = size[0] / width, size[1] / height
    k = np.asarray(k, np.float64)
    maps = _cylinder(size[0], size[1], float(k[0, 0] * sx), float((k[0, 2] + 0.5) * sx - 0.5),
                     float((k[1, 2] + 0.5) * sy - 0.5))
    a, b = _prepared(previous, size, maps), _prepared(current, size, maps)
    (shift_x, _), _ = cv2.phaseCorrelate(a, b, maps[3])
    yaw = float(shift_x) * maps[2]
    return yaw if math.isfinite(yaw) else 0.0


def clip_yaw(frames, k: np.ndarray) -> np.ndarray:
    """:func:`estimate_yaw` between each frame and its predecessor; 0 for the first."""
    out = np.zeros(len(frames))
    for t in range(1, len(frames)):
        out[t] = estimate_yaw(frames[t - 1], frames[t], k=k)
    return out
