"""The 2.5D ray-cast renderer of the built-in world (numpy + OpenCV, no GPU).

Walls reach the ceiling; boxes all have one lower height, so in every image column
the nearest box (if any) hides every box behind it and is drawn over the nearest
wall, which is drawn over the floor and ceiling. A frame is made in five steps, with
no per-pixel numpy arithmetic except one ``np.minimum``:

1. all 320 rays against all segments in two small matrix products, nearest hit per
   column for walls and for boxes (perpendicular depth, position along the segment);
2. per column, the texture column to show, taken from textures stored transposed at
   3 pre-blurred levels (anti-aliasing, chosen by depth) x 8 brightness levels
   (orientation and distance shading), gathered into a *column buffer*;
3. the floor as one ``cv2.warpPerspective`` (nearest) of a pre-blurred, world-sized
   floor texture, darkened with distance, written into the same buffer beside a
   static shaded ceiling;
4. per screen row, the buffer column to read, from lookup tables indexed by the
   quantised inverse depth of the wall and the box; one ``np.minimum`` layers box
   over wall over background because the buffer holds box texels first;
5. one ``cv2.remap`` (nearest) reads every output pixel once.

The camera is a pinhole (``imitgp.data.camera.Camera``, square pixels, optical axis
horizontal) at ``RobotSpec.camera_height`` over the robot's centre.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from imitgp.data.camera import Camera
from imitgp.sim import textures
from imitgp.sim.world import SURFACE_TEXTURES, World

__all__ = ["Renderer"]

_LEVELS = (0.0, 1.0, 2.2)        # pre-blur sigma (texels) of the anti-aliasing levels
_SHADES = 8                      # brightness levels
_SHADE_LO, _SHADE_HI = 0.5, 1.0  # darkest and brightest brightness factors
_Q = 4096                        # inverse-depth quantisation steps (index 0: nothing hit)
_COARSE = 5                      # shading and blur level use q >> _COARSE
_Z_MIN = 0.12                    # nearest depth drawn exactly, m
_FOG_M = 14.0                    # distance (m) at which surfaces are darkened by half the range
_FLOOR_BLUR = 1.2                # pre-blur of the floor texture, texels
_LIGHT = (0.6, 0.8)              # direction of the light, for face brightness


class _Band:
    """One surface family (walls or boxes): textures and row lookup table."""

    def __init__(self, kinds: list[str], height: float, offset: int, fill: np.ndarray,
                 world: World, cam: Camera) -> None:
        self.kinds = kinds
        self.height = height
        self.table = self._textures(kinds, world.seed)
        self.lut = _row_lut(height, offset, fill, world.robot.camera_height, cam)

    @staticmethod
    def _textures(kinds: list[str], seed: int) -> np.ndarray:
        shades = np.linspace(_SHADE_LO, _SHADE_HI, _SHADES, dtype=np.float32)
        blocks = []
        for k, kind in enumerate(kinds):
            rng = np.random.default_rng([seed, 1000 + SURFACE_TEXTURES.index(kind)])
            base = textures.surface_texture(kind, rng).astype(np.float32)
            for sigma in _LEVELS:
                img = cv2.GaussianBlur(base, (0, 0), sigma) if sigma > 0 else base
                for f in shades:
                    blocks.append(np.clip(img * f, 0, 255).astype(np.uint8).T)
        if not blocks:
            return np.zeros((textures.SIZE, textures.SIZE), np.uint8)
        return np.ascontiguousarray(np.concatenate(blocks, axis=0))


def _row_lut(height: float, offset: int, fill: np.ndarray, hc: float, cam: Camera) -> np.ndarray:
    """int16[_Q, H]: buffer column per (quantised inverse depth, screen row)."""
    z = 1.0 / _inverse_depth(np.arange(_Q))
    rows = np.arange(cam.height, dtype=np.float64)
    h = hc - (rows[None, :] - cam.cy) * z[:, None] / cam.fy       # height seen by each row
    on = (h >= 0.0) & (h < height)
    on[0] = False                                                  # q = 0: nothing hit
    v = np.clip(((height - h) / height * textures.SIZE).astype(np.int64), 0, textures.SIZE - 1)
    return np.where(on, offset + v, fill[None, :]).astype(np.int16)


def _inverse_depth(q: np.ndarray) -> np.ndarray:
    """Inverse depth (1/m) at the centre of quantisation step ``q``."""
    return (np.asarray(q, dtype=np.float64) + 0.5) / (_Q * _Z_MIN)


class Renderer:
    """Renders the camera image of a world from a robot pose.

    Parameters
    ----------
    world : World
        The scene.
    camera : Camera
        Image size and intrinsics (``Camera.from_hfov(320, 160, 100.0)`` by default).

    Examples
    --------
    >>> from imitgp.sim.world import load_world
    >>> r = Renderer(load_world("bookshelves"))
    >>> r.render(0.7, 0.7, 0.8).shape
    (160, 320)
    """

    def __init__(self, world: World, camera: Camera | None = None) -> None:
        self.world = world
        self.camera = cam = camera or Camera.from_hfov(320, 160, 100.0)
        self._hc = world.robot.camera_height
        w, h, size = cam.width, cam.height, textures.SIZE
        self._slopes = (cam.cx - np.arange(w, dtype=np.float64)) / cam.fx
        walls, boxes, wall_tex, box_tex = world.segments()
        self._nw = len(walls)
        segs = np.concatenate([walls, boxes])
        self._a = segs[:, :2].copy()
        e = segs[:, 2:] - segs[:, :2]
        self._normal = np.stack([-e[:, 1], e[:, 0]], axis=1)     # [N, 2], unnormalised
        self._k = (self._a * self._normal).sum(axis=1)             # normal . a
        self._w0 = np.stack([self._a[:, 1], -self._a[:, 0]], axis=1)
        self._m = np.concatenate([self._normal, self._w0])
        self._rays = np.stack([np.ones(w), self._slopes])          # camera frame: forward, left
        self._len = np.hypot(e[:, 0], e[:, 1])
        normal = np.stack([-e[:, 1], e[:, 0]], axis=1) / self._len[:, None]
        self._face = 0.8 + 0.2 * np.abs(normal @ np.asarray(_LIGHT))  # Lambert-like, both sides
        self._bg0 = 2 * size                                       # background band start
        self._r0 = math.floor(cam.cy) + 1                          # first floor row
        bg = self._bg0 + np.arange(h)
        big = np.full(h, self._bg0 + h + 1)
        wall_kinds = sorted(set(wall_tex))
        box_kinds = sorted(set(box_tex))
        self._boxes = _Band(box_kinds, world.box_height, 0, big, world, cam)
        self._walls = _Band(wall_kinds, world.wall_height, size, bg, world, cam)
        self._tex_id = np.array([wall_kinds.index(t) for t in wall_tex]
                                + [box_kinds.index(t) for t in box_tex], dtype=np.int64)
        self._buffer = np.zeros((w, self._bg0 + h), np.uint8)
        self._buffer[:, self._bg0:self._bg0 + self._r0] = self._ceiling()[None, :]
        self._cols2 = np.tile(np.arange(w), 2)
        self._seg = np.empty(2 * w, np.int64)
        self._qscale = _Q * _Z_MIN
        heights = np.array([world.wall_height] * self._nw + [world.box_height] * len(boxes))
        self._texel_scale = self._len * size / heights                # u (0..1) -> texels
        self._base = self._variant_table(heights, cam)
        self._map = np.zeros((w, h, 2), np.int16)        # remap's (x, y) map: x = buffer column
        self._map[:, :, 1] = np.arange(w, dtype=np.int16)[:, None]
        self._floor_setup()

    # -- setup ----------------------------------------------------------------------

    def _variant_table(self, heights: np.ndarray, cam: Camera) -> np.ndarray:
        """int64[N, bins]: first texture-table row per (segment, coarse inverse depth).

        It folds the blur level (texel footprint per pixel, from depth) and the
        brightness (face orientation, distance) into one lookup.
        """
        bins = (_Q >> _COARSE) + 1
        z = 1.0 / _inverse_depth((np.arange(bins) << _COARSE) + (1 << (_COARSE - 1)))
        footprint = z[None, :] * (textures.SIZE / (heights[:, None] * cam.fy))
        level = (footprint >= 1.0).astype(np.int64) + (footprint >= 2.2)
        bright = self._face[:, None] * (1.0 - 0.5 * z[None, :] / (z[None, :] + _FOG_M))
        shade = np.clip(((bright - _SHADE_LO) * (_SHADES - 1) / (_SHADE_HI - _SHADE_LO) + 0.5)
                        .astype(np.int64), 0, _SHADES - 1)
        variant = (self._tex_id[:, None] * len(_LEVELS) + level) * _SHADES + shade
        return variant * textures.SIZE

    def _ceiling(self) -> np.ndarray:
        r = np.arange(self._r0, dtype=np.float64)
        frac = (self._r0 - r) / max(self._r0, 1)                   # 1 at the top, 0 at the horizon
        return np.clip(self.world.ceiling_brightness * (0.72 + 0.28 * frac), 0, 255).astype(np.uint8)

    def _floor_setup(self) -> None:
        world, cam = self.world, self.camera
        texel = world.floor_texel_m
        xmin, ymin, xmax, ymax = world.bounds()
        self._floor_origin = (xmin - 0.5, ymin - 0.5)
        shape = (int((ymax - ymin + 1.0) / texel) + 1, int((xmax - xmin + 1.0) / texel) + 1)
        rng = np.random.default_rng([world.seed, 7])
        floor = textures.floor_texture(world.floor, shape, texel, rng)
        self._floor = cv2.GaussianBlur(floor, (0, 0), _FLOOR_BLUR)
        self._floor_border = int(np.median(floor))
        self._k_floor = 1.0 / (self._hc * cam.fy)
        self._a_floor = np.array([[1 / texel, 0, -self._floor_origin[0] / texel],
                                  [0, 1 / texel, -self._floor_origin[1] / texel], [0, 0, 1]])
        rows = np.arange(self._r0, cam.height, dtype=np.float64)
        depth = self._hc * cam.fy / np.maximum(rows - cam.cy, 1e-6)
        fog = 1.0 - 0.35 * depth / (depth + _FOG_M)
        self._floor_fog = np.repeat((fog * 255.0 + 0.5).astype(np.uint8)[None, :], cam.width, axis=0)

    # -- per frame ----------------------------------------------------------------

    def _floor_matrix(self, x: float, y: float, yaw: float) -> np.ndarray:
        """Homography from the transposed floor band (x' = row - r0, y' = column) to texels.

        ``a @ m @ p`` with ``a`` (metres to texels) and ``p`` (band to image coordinates)
        fixed, written out so a frame costs a few float operations, not three matrices.
        """
        cam, k = self.camera, self._k_floor
        c, s = math.cos(yaw), math.sin(yaw)
        fx, cx, cy, r0 = cam.fx, cam.cx, cam.cy, float(self._r0)
        # m = [[s/fx, x k, c - s cx/fx - x cy k], [-c/fx, y k, s + c cx/fx - y cy k], [0, k, -cy k]]
        m00, m01, m02 = s / fx, x * k, c - s * cx / fx - x * cy * k
        m10, m11, m12 = -c / fx, y * k, s + c * cx / fx - y * cy * k
        m21, m22 = k, -cy * k
        # p = [[0, 1, 0], [1, 0, r0], [0, 0, 1]] swaps x', y' and shifts by r0:
        # m @ p = [[m01, m00, m01 r0 + m02], [m11, m10, m11 r0 + m12], [m21, 0, m21 r0 + m22]]
        mp = np.array([[m01, m00, m01 * r0 + m02], [m11, m10, m11 * r0 + m12], [m21, 0.0, m21 * r0 + m22]])
        return self._a_floor @ mp

    def _draw_floor(self, x: float, y: float, yaw: float) -> None:
        cam = self.camera
        band = cv2.warpPerspective(self._floor, self._floor_matrix(x, y, yaw),
                                   (cam.height - self._r0, cam.width),
                                   flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP,
                                   borderMode=cv2.BORDER_CONSTANT, borderValue=self._floor_border)
        self._buffer[:, self._bg0 + self._r0:] = cv2.multiply(band, self._floor_fog, scale=1.0 / 255.0)

    def _columns(self, x: float, y: float, yaw: float):
        """Nearest wall and box hit per column.

        Returns
        -------
        q : int64[2, W]
            Quantised inverse depth of the nearest wall and box (0: nothing hit).
        table_row : int64[2, W]
            Row of the band's texture table to show.
        z : float64[2, W]
            Perpendicular depth in m (inf where nothing is hit).
        """
        c, s = math.cos(yaw), math.sin(yaw)
        d = np.array([[c, -s], [s, c]]) @ self._rays                   # [2, W] ray directions
        m = self._m                                                    # [2N, 2]: normals, then w
        n = len(m) // 2
        np.add(self._w0, (-y, x), out=m[n:])                           # (ay - y, -(ax - x))
        r = m @ d                                                      # [2N, W]
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / r[:n]
            t = (self._k - self._normal @ (x, y))[:, None] * inv       # depth along each ray
            u = r[n:] * inv                                            # position on the segment, 0..1
            t[(np.abs(u - 0.5) > 0.5) | (t <= 1e-9)] = np.inf
            nw, w = self._nw, len(self._slopes)
            seg = self._seg
            seg[:w] = np.argmin(t[:nw], axis=0) if nw else 0
            seg[w:] = np.argmin(t[nw:], axis=0) + nw if n > nw else 0
            cols = self._cols2
            z = t[seg, cols]
            if n == nw:
                z[w:] = np.inf
            q = np.minimum(self._qscale / z, _Q - 1).astype(np.int64)     # inf depth -> 0
            texel = (u[seg, cols] * self._texel_scale[seg]).astype(np.int64)
        texel &= textures.SIZE - 1
        table_row = self._base[seg, q >> _COARSE]
        table_row += texel
        if n == nw:
            table_row[w:] = 0                                          # no boxes at all
        return q.reshape(2, w), table_row.reshape(2, w), z.reshape(2, w)

    def render(self, x: float, y: float, yaw: float) -> np.ndarray:
        """The camera image at pose (x m, y m, yaw rad) as uint8[height, width]."""
        q, table_row, z = self._columns(x, y, yaw)
        size = textures.SIZE
        qb = q[1]
        qb[z[1] >= z[0]] = 0
        buf = self._buffer
        if qb.any():                                                   # some box is visible
            buf[:, :size] = self._boxes.table[table_row[1]]
        buf[:, size:2 * size] = self._walls.table[table_row[0]]
        self._draw_floor(x, y, yaw)
        np.minimum(self._boxes.lut[qb], self._walls.lut[q[0]], out=self._map[:, :, 0])
        return cv2.transpose(cv2.remap(buf, self._map, None, cv2.INTER_NEAREST))

    def depth(self, x: float, y: float, yaw: float) -> np.ndarray:
        """Perpendicular depth in m of the nearest wall or box in each column (inf if none)."""
        _, _, z = self._columns(x, y, yaw)
        return z.min(axis=0)
