"""2D geometry of the built-in world: distances to segments, distance grids, rays.

Segments are rows ``(x0, y0, x1, y1)`` in metres of a float64[N, 4] array. This module
owns the exact point-to-segment distance (the 18 cm contact rule of sec. 4.1 and the
collision test), a precomputed 1 cm distance grid that answers the common far-from-
everything case in well under a microsecond, and the all-rays x all-segments
intersection used by the renderer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

__all__ = ["DistanceGrid", "clearance", "nearest_point", "ray_hits"]


def clearance(segments: np.ndarray, x: float, y: float) -> float:
    """Exact distance in m from point (x, y) to the nearest segment (inf if none)."""
    if len(segments) == 0:
        return math.inf
    d, _, _ = _point_segment(segments, x, y)
    return float(np.sqrt(d.min()))


def nearest_point(segments: np.ndarray, x: float, y: float) -> tuple[float, float, float]:
    """Nearest point on any segment: (distance m, px, py)."""
    d, px, py = _point_segment(segments, x, y)
    i = int(np.argmin(d))
    return float(math.sqrt(d[i])), float(px[i]), float(py[i])


def _point_segment(segments: np.ndarray, x: float, y: float):
    ax, ay, bx, by = segments[:, 0], segments[:, 1], segments[:, 2], segments[:, 3]
    dx, dy = bx - ax, by - ay
    t = ((x - ax) * dx + (y - ay) * dy) / (dx * dx + dy * dy)
    np.clip(t, 0.0, 1.0, out=t)
    px, py = ax + t * dx, ay + t * dy
    return (px - x) ** 2 + (py - y) ** 2, px, py


@dataclass(frozen=True)
class DistanceGrid:
    """Distance to the nearest segment on a regular grid (default 1 cm cells).

    Attributes
    ----------
    origin : (x, y)
        World coordinates in m of cell (0, 0)'s centre.
    cell : float
        Cell size in m.
    dist : float32[rows, cols]
        Distance in m from each cell centre to the nearest segment; rasterisation
        makes it at most about one cell too large or small.
    """

    origin: tuple[float, float]
    cell: float
    dist: np.ndarray

    @classmethod
    def build(cls, segments: np.ndarray, bounds: tuple[float, float, float, float],
              *, cell: float = 0.01, margin: float = 0.5) -> DistanceGrid:
        """Rasterise ``segments`` over ``bounds`` (xmin, ymin, xmax, ymax) plus a margin."""
        x0, y0 = bounds[0] - margin, bounds[1] - margin
        cols = math.ceil((bounds[2] + margin - x0) / cell) + 1
        rows = math.ceil((bounds[3] + margin - y0) / cell) + 1
        free = np.full((rows, cols), 255, np.uint8)
        shift = 4
        scale = (1 << shift) / cell
        for s in segments:
            p0 = (round((s[0] - x0) * scale), round((s[1] - y0) * scale))
            p1 = (round((s[2] - x0) * scale), round((s[3] - y0) * scale))
            cv2.line(free, p0, p1, 0, 1, cv2.LINE_8, shift)
        dist = cv2.distanceTransform(free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        return cls(origin=(x0, y0), cell=cell, dist=(dist * cell).astype(np.float32))

    def lookup(self, x: float, y: float) -> float:
        """Grid distance in m at (x, y); 0 outside the grid."""
        c = int((x - self.origin[0]) / self.cell + 0.5)
        r = int((y - self.origin[1]) / self.cell + 0.5)
        if 0 <= r < self.dist.shape[0] and 0 <= c < self.dist.shape[1]:
            return float(self.dist[r, c])
        return 0.0


def ray_hits(segments: np.ndarray, ox: float, oy: float, dx: np.ndarray,
             dy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nearest hit of each ray ``o + t (dx, dy)`` (t > 0) with any segment.

    Parameters
    ----------
    segments : float64[N, 4]
        Segments in m.
    ox, oy : float
        Ray origin in m.
    dx, dy : float64[R]
        Ray directions (any length; t is in units of that length).

    Returns
    -------
    t : float64[R]
        Ray parameter of the nearest hit, ``inf`` where a ray hits nothing.
    index : int64[R]
        Segment hit (0 where nothing is hit).
    u : float64[R]
        Distance in m along the hit segment from its first point.
    """
    if len(segments) == 0:
        n = len(dx)
        return np.full(n, np.inf), np.zeros(n, np.int64), np.zeros(n)
    ax, ay = segments[:, 0], segments[:, 1]
    ex, ey = segments[:, 2] - ax, segments[:, 3] - ay
    wx, wy = ax - ox, ay - oy
    # Solve t d - s e = w for every ray x segment pair (Cramer's rule).
    den = dx[:, None] * (-ey)[None, :] + dy[:, None] * ex[None, :]
    num_t = wx * (-ey) + wy * ex                      # [N]
    num_s = dx[:, None] * wy[None, :] - dy[:, None] * wx[None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / den
        t = num_t[None, :] * inv
        s = num_s * inv
    bad = ~((t > 1e-9) & (s >= 0.0) & (s <= 1.0))
    t[bad] = np.inf
    idx = np.argmin(t, axis=1)
    rows = np.arange(len(dx))
    tt = t[rows, idx]
    length = np.hypot(ex, ey)
    u = s[rows, idx] * length[idx]
    return tt, idx, np.nan_to_num(u)
