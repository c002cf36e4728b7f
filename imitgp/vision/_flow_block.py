"""Private helper of :mod:`imitgp.vision.flow`: the block-matching search itself.

Sum of absolute differences (as a mean per block) for every integer displacement,
argmin per block, parabola refinement. Conventions are those of
:mod:`imitgp.vision.flow`: the vector (u, v) of a block says where its content went,
``cur(x + u, y + v) ~= prev(x, y)``.
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["match_blocks"]


def match_blocks(prev: np.ndarray, cur: np.ndarray, *, block: int, search: int) -> np.ndarray:
    """One displacement per block of ``prev``, float32[rows, cols, 2], pixels of these images.

    The grid has ``max(1, round(side / block))`` blocks along each side; the mean
    absolute difference of every block with ``cur`` displaced by each integer (dx, dy)
    in [-search, search]^2 (border replicated) is ``cv2.absdiff`` then a
    ``cv2.resize`` ``INTER_AREA`` to the grid, which handles any image size. The best
    displacement, ties broken toward the smallest, is refined along x and y by
    :func:`_parabola`.
    """
    height, width = prev.shape
    grid = (max(1, round(width / block)), max(1, round(height / block)))  # (cols, rows)
    padded = cv2.copyMakeBorder(cur, search, search, search, search, cv2.BORDER_REPLICATE)
    side = 2 * search + 1
    cost = np.empty((side, side, grid[1] * grid[0]), np.float32)
    for row in range(side):  # dy = row - search
        for col in range(side):  # dx = col - search
            diff = cv2.absdiff(prev, padded[row : row + height, col : col + width])
            cost[row, col] = cv2.resize(diff, grid, interpolation=cv2.INTER_AREA).ravel()
    offsets = np.arange(side) - search
    order = np.argsort((offsets[:, None] ** 2 + offsets[None, :] ** 2).ravel(), kind="stable")
    flat = cost.reshape(side * side, -1)
    best = order[np.argmin(flat[order], axis=0)]
    best_row, best_col = np.divmod(best, side)
    cells = np.arange(flat.shape[1])
    u = _parabola(cost, best_row, best_col, cells, axis=1) + offsets[best_col]
    v = _parabola(cost, best_row, best_col, cells, axis=0) + offsets[best_row]
    return np.dstack((u.reshape(grid[1], grid[0]), v.reshape(grid[1], grid[0]))).astype(np.float32)


def _parabola(
    cost: np.ndarray, row: np.ndarray, col: np.ndarray, cells: np.ndarray, *, axis: int
) -> np.ndarray:
    """Sub-pixel offset in [-1/2, 1/2] of the cost minimum along ``axis`` (0 rows, 1 cols).

    (c- - c+) / (2 (c- - 2 c0 + c+)) through the costs either side of the best
    displacement, where both exist and the curvature is positive; else 0.
    """
    side = cost.shape[0]
    index = row if axis == 0 else col
    inner = (index > 0) & (index < side - 1)
    lo, hi = np.clip(index - 1, 0, side - 1), np.clip(index + 1, 0, side - 1)
    c_zero = cost[row, col, cells]
    if axis == 0:
        c_minus, c_plus = cost[lo, col, cells], cost[hi, col, cells]
    else:
        c_minus, c_plus = cost[row, lo, cells], cost[row, hi, cells]
    curvature = c_minus - 2.0 * c_zero + c_plus
    ok = inner & (curvature > 1e-12 * (np.abs(c_zero) + 1.0))
    offset = np.where(ok, (c_minus - c_plus) / np.where(ok, 2.0 * curvature, 1.0), 0.0)
    return np.clip(offset, -0.5, 0.5)
