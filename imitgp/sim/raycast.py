"""The 2.5D ray-cast renderer of the built-in world (numpy + OpenCV, no GPU).

Walls reach the ceiling; boxes all have one lower height, so in every image column
the nearest box (if any) hides every box behind it and is drawn over the nearest
wall, which is drawn over the floor and ceiling. A frame is made in five steps, with
no per-pixel numpy arithmetic except one ``np.minimum``:

1. all 320 rays against all segments in one small matrix product, nearest hit per
   column for walls and for boxes (perpendicular depth, position along the segment);
   box faces turned away from the camera or out of the field of view are left out;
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
_ONE = np.uint64(0x3FF0000000000000)   # bits of 1.0: 0 <= u <= 1 iff bits(u) <= bits(1.0)
_INF = np.uint64(0x7FF0000000000000)   # bits of inf: the key of no hit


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
        self._qscale = _Q * _Z_MIN
        heights = np.array([world.wall_height] * self._nw + [world.box_height] * len(boxes))
        self._texel_scale = self._len * size / heights                # u (0..1) -> texels
        self._base = self._variant_table(heights, cam)
        self._map = np.zeros((w, h, 2), np.int16)        # remap's (x, y) map: x = buffer column
        self._map[:, :, 1] = np.arange(w, dtype=np.int16)[:, None]
        self._floor_setup()
        self._frame_setup()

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
        self._floor_band = np.empty((cam.width, cam.height - self._r0), np.uint8)

    def _frame_setup(self) -> None:
        """Buffers reused by every frame (no per-frame allocation of the big arrays)."""
        n, nw, w, h = len(self._k), self._nw, len(self._slopes), self.camera.height
        self._n = n
        self._d = np.empty((2, w))
        self._r = np.empty((2 * n, w))
        self._nk = np.concatenate([-self._normal, self._k[:, None]], axis=1)   # kk = nk @ (x, y, 1)
        self._m2 = np.empty((2 * n, 2))
        self._ok = np.empty((n, w), bool)
        index = np.r_[np.arange(nw), np.arange(n - nw)].astype(np.uint64)   # within its family
        self._idx = np.repeat(index[:, None], w, axis=1)
        self._kmin = np.empty((2, w), np.uint64)
        low_bits = max(1, (max(nw, n - nw, 1) - 1).bit_length())   # hit keys: index in low bits
        self._low = np.uint64((1 << low_bits) - 1)
        self._high = ~self._low
        self._segoff = np.r_[np.zeros(w, np.int64), np.full(w, nw)]
        self._all_rows = np.arange(n)
        self._cull_setup()
        self._rows = np.arange(n)                                    # segments drawn this frame
        self._colflat = np.tile(np.arange(w), 2)
        self._bins = (_Q >> _COARSE) + 1
        self._baseflat = self._base.ravel()
        self._lut_a = np.empty((w, h), np.int16)

    def _cull_setup(self) -> None:
        """float64[4, Nb, 9]: per box face, four quantities that must all be negative for it
        to be hit, linear in (c, s, x c, x s, y c, y s, x, y, 1) of the pose.

        With (f, l) the box centre in camera coordinates (forward, left), R its
        half-diagonal (plus a margin), T the largest ray slope and K = sqrt(1 + T^2):
        the face must face the camera (-kk < 0) and the disc of radius R around the
        centre must reach the field of view: -f - R, (l - T f) / K - R, (-l - T f) / K - R.
        Leaving out a face that no ray can hit changes no pixel.
        """
        nw, n = self._nw, len(self._k)
        boxes = self.world.boxes
        cull = np.zeros((4, n - nw, 9))
        if n == nw:
            self._cull = cull.reshape(0, 9)
            return
        centre = np.repeat(np.array([b.center for b in boxes], dtype=np.float64), 4, axis=0)
        radius = np.repeat(np.array([math.hypot(*b.size) / 2.0 for b in boxes]), 4) * 1.001 + 1e-3
        big_x, big_y = centre[:, 0], centre[:, 1]
        zero, one = np.zeros(n - nw), np.ones(n - nw)
        f = np.stack([big_x, big_y, -one, zero, zero, -one, zero, zero, zero], axis=1)
        l = np.stack([big_y, -big_x, zero, one, -one, zero, zero, zero, zero], axis=1)
        r = np.zeros((n - nw, 9))
        r[:, 8] = radius
        t = float(np.abs(self._slopes).max())
        k = math.sqrt(1.0 + t * t)
        cull[0, :, 6:] = -self._nk[nw:]                              # -kk = nx x + ny y - k
        cull[1] = -f - r
        cull[2] = (l - t * f) / k - r
        cull[3] = (-l - t * f) / k - r
        self._cull = cull.reshape(4 * (n - nw), 9)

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
        band = self._floor_band
        cv2.warpPerspective(self._floor, self._floor_matrix(x, y, yaw),
                            (cam.height - self._r0, cam.width), dst=band,
                            flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP,
                            borderMode=cv2.BORDER_CONSTANT, borderValue=self._floor_border)
        cv2.multiply(band, self._floor_fog, dst=band, scale=1.0 / 255.0)
        self._buffer[:, self._bg0 + self._r0:] = band

    def _columns(self, x: float, y: float, yaw: float):
        """Nearest wall and box hit per column.

        Every ray against every segment at once: ``t`` (depth along the ray, which is
        the perpendicular depth since rays have unit forward component) and ``u``
        (position on the segment, 0..1) come from one matrix product whose rows are
        pre-divided by ``normal . (a - p)``, so ``t = 1 / r`` and ``u = r' t``. The
        nearest hit of each family is one unsigned minimum over keys made of the bits
        of ``t`` (positive doubles order as integers; negative depths and NaN sort
        last) with the segment index in the lowest bits (5 for up to 32 walls or
        boxes); misses get the key of inf. The result is the same as an argmin over
        exact depths except between hits within 2^-47 of each other (a ray through a
        corner), where the lower index wins.

        Returns
        -------
        q : int64[2, W]
            Quantised inverse depth of the nearest wall and box (0: nothing hit).
        table_row : int64[2, W]
            Row of the band's texture table to show.
        z : float64[2, W]
            Perpendicular depth in m (inf where nothing is hit), to 2^-47 relative.
        """
        c, s = math.cos(yaw), math.sin(yaw)
        d = np.matmul(np.array(((c, -s), (s, c))), self._rays, out=self._d)   # [2, W] rays
        n, nw, w = self._n, self._nw, len(self._slopes)
        m = self._m                                                  # [2N, 2]: normals, then w
        np.add(self._w0, np.array((-y, x)), out=m[n:])               # (ay - y, -(ax - x))
        kk = self._nk @ np.array((x, y, 1.0))                        # normal . (a - p)
        # box faces seen from behind (kk <= 0: corners are counter-clockwise) are hidden by
        # the front faces of their box, and boxes out of the field of view are not hit:
        # leave them out (see _cull_setup)
        rows, ms, nb = self._all_rows, m.reshape(2, n, 2), n - nw
        if nb:
            v = np.array((c, s, x * c, x * s, y * c, y * s, x, y, 1.0))
            front = np.flatnonzero((self._cull @ v).reshape(4, nb).max(axis=0) < 0.0)
            if len(front) < nb:
                nb = len(front)
                rows = self._rows[:nw + nb]
                np.add(front, nw, out=rows[nw:])
                ms = ms[:, rows]
                kk = kk[rows]
        ne = nw + nb
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            m2 = self._m2[:2 * ne]
            np.divide(ms, kk[None, :, None], out=m2.reshape(2, ne, 2))
            r = np.matmul(m2, d, out=self._r[:2 * ne])               # [2N, W]
            t = np.divide(1.0, r[:ne], out=r[:ne])                   # depth along each ray
            u = np.multiply(r[ne:], t, out=r[ne:])                   # position on the segment
            key = t.view(np.uint64)                                  # in place: t is not needed
            key &= self._high
            key |= self._idx[:ne]
            bad = np.greater(u.view(np.uint64), _ONE, out=self._ok[:ne])   # not 0 <= u <= 1
            np.putmask(key, bad, _INF)
            kmin = self._kmin
            if nw:
                np.minimum.reduce(key[:nw], axis=0, out=kmin[0])
            else:
                kmin[0] = _INF
            if nb:
                np.minimum.reduce(key[nw:], axis=0, out=kmin[1])
            else:
                kmin[1] = _INF
            kf = np.minimum(kmin.reshape(-1), _INF)                  # only hits behind: inf
            local = (kf & self._low).astype(np.int64)
            if nb:
                local += self._segoff
            z = (kf & self._high).view(np.float64)
            q = np.minimum(self._qscale / z, _Q - 1).astype(np.int64)   # inf depth -> 0
            seg = rows.take(local)
            fi = local * w
            fi += self._colflat
            texel = (u.reshape(-1).take(fi) * self._texel_scale.take(seg)).astype(np.int64)
        texel &= textures.SIZE - 1
        table_row = self._baseflat.take(seg * self._bins + (q >> _COARSE))
        table_row += texel
        if not nb:
            table_row[w:] = 0                                        # no box face seen
        return q.reshape(2, w), table_row.reshape(2, w), z.reshape(2, w)

    def render(self, x: float, y: float, yaw: float) -> np.ndarray:
        """The camera image at pose (x m, y m, yaw rad) as uint8[height, width]."""
        q, table_row, z = self._columns(x, y, yaw)
        size = textures.SIZE
        buf = self._buffer
        a = self._lut_a
        np.take(self._walls.lut, q[0], axis=0, out=a, mode="clip")
        seen = np.flatnonzero(z[1] < z[0])                           # columns where a box shows
        if len(seen):
            buf[seen, :size] = self._boxes.table[table_row[1, seen]]
            a[seen] = np.minimum(a[seen], self._boxes.lut[q[1, seen]])
        buf[:, size:2 * size] = self._walls.table[table_row[0]]
        self._draw_floor(x, y, yaw)
        self._map[:, :, 0] = a
        return cv2.transpose(cv2.remap(buf, self._map, None, cv2.INTER_NEAREST))

    def depth(self, x: float, y: float, yaw: float) -> np.ndarray:
        """Perpendicular depth in m of the nearest wall or box in each column (inf if none)."""
        _, _, z = self._columns(x, y, yaw)
        return z.min(axis=0)
