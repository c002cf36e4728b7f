"""Private helpers of :mod:`imitgp.vision.flow`: input checks, the image pyramid, warping.

One coarse-to-fine driver (:func:`coarse_to_fine`) serves Horn-Schunck and
Lucas-Kanade: it builds the same fixed ``cv2.pyrDown`` pyramid of both frames and
hands each level's solver the previous frame, the current frame and the flow
upsampled from the coarser level. Conventions are those of :mod:`imitgp.vision.flow`.
"""

from __future__ import annotations

from collections.abc import Callable

import cv2
import numpy as np

__all__ = [
    "LARGE_VALUE",
    "MIN_LEVEL_SIZE",
    "as_image",
    "as_pair",
    "coarse_to_fine",
    "finite_flow",
    "level_count",
    "rescale_pair",
    "warp",
]

MIN_LEVEL_SIZE = 8
"""A pyramid level is added only if both its sides are at least this many pixels."""

LARGE_VALUE = 1.0e6
"""Gray-level magnitude above which a pair is scaled down before estimation.

Squared gradients of such images would overflow float32 in the least-squares
sums. Horn-Schunck scales alpha^2 by the same factor squared, so its flow is the
one of the unscaled problem; Lucas-Kanade keeps its epsilon in the scaled units
(relatively a little stronger there, and it cannot underflow).
"""

Plane = np.ndarray | None
Solver = Callable[[np.ndarray, np.ndarray, Plane, Plane, int], tuple[np.ndarray, np.ndarray]]


def as_image(image: np.ndarray, name: str) -> np.ndarray:
    """``image`` as a C-contiguous float32[H, W] array (a copy only when needed)."""
    array = np.asarray(image)
    if array.ndim != 2 or array.shape[0] < 1 or array.shape[1] < 1:
        raise ValueError(
            f"{name} must be a 2-D image (H, W) with H, W >= 1, got shape {array.shape}"
        )
    return np.ascontiguousarray(array, dtype=np.float32)


def as_pair(prev: np.ndarray, cur: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Both frames as float32[H, W], checked to have the same shape."""
    prev, cur = as_image(prev, "prev"), as_image(cur, "cur")
    if prev.shape != cur.shape:
        raise ValueError(f"prev and cur must have the same shape, got {prev.shape} and {cur.shape}")
    return prev, cur


def rescale_pair(prev: np.ndarray, cur: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Scale both frames down together when they exceed :data:`LARGE_VALUE`.

    Returns the (possibly new) frames and the factor ``s`` they were multiplied by
    (1.0 when untouched); a solver multiplies its gray-level-squared parameters by
    ``s**2``. Non-finite values are left alone (the output guard handles them).
    """
    lo_p, hi_p, _, _ = cv2.minMaxLoc(prev)
    lo_c, hi_c, _, _ = cv2.minMaxLoc(cur)
    peak = max(abs(lo_p), abs(hi_p), abs(lo_c), abs(hi_c))
    if not (peak > LARGE_VALUE and np.isfinite(peak)):
        return prev, cur, 1.0
    scale = LARGE_VALUE / peak
    return prev * np.float32(scale), cur * np.float32(scale), scale


def finite_flow(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Merge the planes into float32[H, W, 2], NaN -> 0, components clipped to +-max(H, W).

    A displacement larger than the image cannot be observed, so the clip changes
    nothing a real estimate gives; it bounds what degenerate input might produce.
    """
    flow = cv2.merge((u, v))
    limit = float(max(flow.shape[0], flow.shape[1]))
    cv2.patchNaNs(flow.reshape(flow.shape[0], -1), 0.0)
    np.clip(flow, -limit, limit, out=flow)
    return flow


def level_count(shape: tuple[int, ...], levels: int) -> int:
    """How many of ``levels`` pyramid levels an image of ``shape`` gets (at least 1).

    Each ``cv2.pyrDown`` halves the sides (rounding up); a level is added only while
    both of its sides stay at least :data:`MIN_LEVEL_SIZE` pixels.
    """
    height, width = shape[0], shape[1]
    count = 1
    while count < levels:
        height, width = (height + 1) // 2, (width + 1) // 2
        if min(height, width) < MIN_LEVEL_SIZE:
            break
        count += 1
    return count


def pyramid(image: np.ndarray, count: int) -> list[np.ndarray]:
    """``count`` levels, finest first, each ``cv2.pyrDown`` of the one before."""
    levels = [image]
    for _ in range(count - 1):
        levels.append(cv2.pyrDown(levels[-1]))
    return levels


def upsample(plane: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """One flow component of a coarser level brought to ``shape``: ``cv2.pyrUp``, times 2.

    ``pyrDown`` keeps coarse pixel i at fine pixel 2i, so ``pyrUp`` is its exact
    geometric inverse and displacements scale by exactly 2 (also for odd sizes).
    """
    up = cv2.pyrUp(plane, dstsize=(shape[1], shape[0]))
    up *= np.float32(2.0)
    return up


def warp(image: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``image(x + u, y + v)`` sampled bilinearly at every pixel (border replicated)."""
    height, width = image.shape
    map_x = np.add(u, np.arange(width, dtype=np.float32)[None, :])
    map_y = np.add(v, np.arange(height, dtype=np.float32)[:, None])
    return cv2.remap(image, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def coarse_to_fine(prev: np.ndarray, cur: np.ndarray, solver: Solver, *, levels: int) -> np.ndarray:
    """Run ``solver(prev_l, cur_l, u0, v0, level) -> (u, v)`` from the coarsest level to the finest.

    ``u0, v0`` (float32[h, w] each) are None at the coarsest level and the
    upsampled result of the level below elsewhere; the solver warps ``cur_l`` by
    them as it needs, and may overwrite them (they are fresh arrays). ``level`` is 0
    at full resolution. Returns the finest level's flow, float32[H, W, 2], through
    :func:`finite_flow`.
    """
    count = level_count(prev.shape, levels)
    prevs, curs = pyramid(prev, count), pyramid(cur, count)
    u, v = solver(prevs[-1], curs[-1], None, None, count - 1)
    for index in range(count - 2, -1, -1):
        shape = prevs[index].shape
        u, v = solver(prevs[index], curs[index], upsample(u, shape), upsample(v, shape), index)
    return finite_flow(u, v)
