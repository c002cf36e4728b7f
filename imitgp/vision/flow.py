"""Dense optical flow between two frames, its de-rotation and its projections (sec. 3.2).

Barate & Manzanera 2009, sec. 3.2 and Table 1: three flow estimators (Horn &
Schunck's global regularisation, Lucas & Kanade's local least squares, simple block
matching), the de-rotation that "first eliminates the rotation movement", and the
projections of a flow field back to an image (horizontal, vertical, Euclidean and
Manhattan norms, time to contact from the divergence).

Conventions
-----------
- An image is ``float32[H, W]`` in gray-level units (0..255 for camera frames, but
  any finite float is accepted: upstream filters change the range).
- A flow is ``float32[H, W, 2]`` in pixels per frame: channel 0 is u (x, right
  positive), channel 1 is v (y, down positive). It is the motion *from the previous
  frame to the current one*: ``cur(x + u, y + v) ~= prev(x, y)`` at every pixel
  (x, y) of the previous frame.
- Pixel (x, y) is the centre of column x, row y; (0, 0) is the top-left pixel.
- Every function is pure and deterministic, never modifies its inputs, returns
  float32 and returns finite values for finite input of any size down to 1x1.
  The estimators end with a guard (NaN -> 0, components clipped to +-max(H, W)
  pixels) that only ever acts on degenerate input; pairs above 1e6 gray levels are
  scaled down first (alpha^2 with them) so squared gradients cannot overflow.

Fixed choices (the paper gives none; see ``docs/flow.md`` for accuracy and speed):
the pyramid (:data:`PYRAMID_LEVELS` levels of ``cv2.pyrDown``, none smaller than
8 pixels), Horn-Schunck iterations (:data:`HS_ITERATIONS` per level), Lucas-Kanade
warps (:data:`LK_ITERATIONS` per level), the block-matching block and search sizes
(:data:`BM_BLOCK`, :data:`BM_SEARCH`, at half resolution) and the time-to-contact
bound (:data:`TTC_LIMIT`).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from imitgp.vision._flow_block import match_blocks
from imitgp.vision._flow_pyramid import (
    as_image,
    as_pair,
    coarse_to_fine,
    finite_flow,
    level_count,
    rescale_pair,
    warp,
)

__all__ = [
    "BM_BLOCK",
    "BM_SEARCH",
    "HS_EPSILON",
    "HS_ITERATIONS",
    "LK_EPSILON",
    "LK_ITERATIONS",
    "PYRAMID_LEVELS",
    "TTC_LIMIT",
    "TTC_SIGMA",
    "block_matching",
    "derotate",
    "divergence",
    "euclidean_norm",
    "horizontal",
    "horn_schunck",
    "lucas_kanade",
    "manhattan_norm",
    "time_to_contact",
    "vertical",
]

PYRAMID_LEVELS = 4
"""Levels of the coarse-to-fine pyramid (full, 1/2, 1/4, 1/8 resolution), fewer on small images."""

HS_ITERATIONS = 5
"""Horn-Schunck Jacobi iterations at each pyramid level."""

HS_EPSILON = 1.0e-3
"""Added to alpha^2 + Ix^2 + Iy^2, (gray level / pixel)^2: alpha^2 = 0 on a flat image."""

LK_ITERATIONS = 1
"""Lucas-Kanade warps (Gauss-Newton steps) at each pyramid level."""

LK_EPSILON = 1.0e-2
"""Tikhonov term added to the structure tensor's diagonal, (gray level / pixel)^2."""

BM_BLOCK = 8
"""Block-matching block side, pixels of the half-resolution image (16 at full resolution)."""

BM_SEARCH = 4
"""Block-matching search range, +-pixels of the half-resolution image (+-8 at full resolution)."""

TTC_LIMIT = 1000.0
"""Bound of the time to contact, frames: |TTC| is clipped to it (|divergence| < 2 / TTC_LIMIT)."""

TTC_SIGMA = 1.0
"""Standard deviation (pixels) of the Gaussian that smooths the divergence before 2 / div."""

# Horn & Schunck 1981 discretisation: first differences averaged over the 2x2x2 cube
# of both frames, and the neighbour average with weights 1/6 (edges) and 1/12
# (corners). cv2.filter2D correlates; anchor (1, 1) puts the cube on rows/columns
# (i-1, i), so the estimate at (x, y) belongs to the cube centred at (x-1/2, y-1/2),
# the same stencil as pyoptflow's convolve2d(..., "same").
_HS_DX = np.array([[-1.0, 1.0], [-1.0, 1.0]], np.float32) * np.float32(0.25)
_HS_DY = np.array([[-1.0, -1.0], [1.0, 1.0]], np.float32) * np.float32(0.25)
_HS_DT = np.full((2, 2), 0.25, np.float32)
_HS_AVERAGE = np.array(
    [[1.0, 2.0, 1.0], [2.0, 0.0, 2.0], [1.0, 2.0, 1.0]], np.float32
) / np.float32(12.0)
_CUBE_ANCHOR = (1, 1)
_BORDER = cv2.BORDER_REPLICATE


def _check_nonnegative(name: str, value: float) -> float:
    value = float(value)
    if not (value >= 0.0 and math.isfinite(value)):
        raise ValueError(f"{name} must be a finite number >= 0, got {value}")
    return value


def _check_count(name: str, value: int, lo: int, hi: int | None = None) -> int:
    try:
        whole = int(value)
    except (TypeError, ValueError, OverflowError):
        whole = None
    if isinstance(value, bool) or whole is None or whole != value:
        raise ValueError(f"{name} must be an integer, got {value!r}")
    value = whole
    if value < lo or (hi is not None and value > hi):
        bound = f">= {lo}" if hi is None else f"in {lo}..{hi}"
        raise ValueError(f"{name} must be {bound}, got {value}")
    return value


# ---------------------------------------------------------------------------------------
# De-rotation


def _yaw_homography(k: np.ndarray, yaw_rad: float) -> np.ndarray:
    """The homography ``K R K^-1`` that maps previous-frame pixels to current-frame pixels.

    Sign derivation. Camera axes: x right, y down, z forward; the robot turns about the
    camera's y axis (a level camera). Turning left by yaw (CCW seen from above,
    positive) turns the forward axis toward -x: in previous-camera coordinates the
    new axes are x' = (cos, 0, sin), y' = (0, 1, 0), z' = (-sin, 0, cos). A fixed
    point P has current coordinates (x'.P, y'.P, z'.P), i.e. P_cur = R P_prev with
    R = [[cos, 0, sin], [0, 1, 0], [-sin, 0, cos]] (the usual rotation about y by
    +yaw). A point straight ahead, P_prev = (0, 0, 1), becomes (sin, 0, cos): x > 0,
    so scene content moves right when the robot turns left. Pixels follow
    p_cur ~ K R K^-1 p_prev.
    """
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    rotation = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    return k @ rotation @ np.linalg.inv(k)


def derotate(prev: np.ndarray, *, k: np.ndarray, yaw_rad: float) -> np.ndarray:
    """Warp the previous frame by the camera rotation between it and the current frame.

    After it, a pure camera rotation leaves (nearly) zero flow between the
    de-rotated previous frame and the current one; what remains is the
    translational flow that carries depth (sec. 3.2: "the rotation movement is
    first eliminated").

    Parameters
    ----------
    prev : float32[H, W]
        Previous frame, gray levels.
    k : float[3, 3]
        Pinhole intrinsics of an image of this size (focal lengths and principal
        point in pixels; rescale them when the image was subsampled).
    yaw_rad : float
        The robot's heading change from ``prev`` to the current frame, radians,
        counter-clockwise seen from above (turning left) positive. When the robot
        turns left, scene content moves right in the image.

    Returns
    -------
    float32[H, W]
        ``prev`` seen with the current frame's orientation: ``cv2.warpPerspective``
        by ``K R K^-1`` (R the rotation about the camera's y axis, x right, y down,
        z forward), bilinear, border replicated.

    Notes
    -----
    The camera is assumed level (its y axis along the robot's yaw axis); only the
    yaw is removed. ``yaw_rad = 0`` returns a copy of ``prev``. Any finite angle is
    accepted; beyond half the field of view little of ``prev`` stays in view and
    the rest is the replicated border.
    """
    prev = as_image(prev, "prev")
    k = np.asarray(k, dtype=np.float64)
    if k.shape != (3, 3) or not np.all(np.isfinite(k)) or k[0, 0] <= 0 or k[1, 1] <= 0:
        raise ValueError(
            f"k must be a finite 3x3 intrinsic matrix with fx, fy > 0, got {k.tolist()}"
        )
    if not math.isfinite(yaw_rad):
        raise ValueError(f"yaw_rad must be a finite angle in radians, got {yaw_rad}")
    if yaw_rad == 0.0:
        return prev.copy()
    height, width = prev.shape
    homography = _yaw_homography(k, float(yaw_rad))
    return cv2.warpPerspective(
        prev, homography, (width, height), flags=cv2.INTER_LINEAR, borderMode=_BORDER
    )


# ---------------------------------------------------------------------------------------
# Horn & Schunck


def _hs_derivatives(prev: np.ndarray, cur: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Horn & Schunck's Ex, Ey, Et: first differences averaged over the 2x2x2 cube."""
    both = cv2.add(prev, cur)
    change = cv2.subtract(cur, prev)
    ix = cv2.filter2D(both, -1, _HS_DX, anchor=_CUBE_ANCHOR, borderType=_BORDER)
    iy = cv2.filter2D(both, -1, _HS_DY, anchor=_CUBE_ANCHOR, borderType=_BORDER)
    it = cv2.filter2D(change, -1, _HS_DT, anchor=_CUBE_ANCHOR, borderType=_BORDER)
    return ix, iy, it


def _hs_iterate(
    ix: np.ndarray,
    iy: np.ndarray,
    it: np.ndarray,
    u0: np.ndarray | None,
    v0: np.ndarray | None,
    *,
    alpha2: float,
    iterations: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Jacobi iterations of Horn & Schunck, linearised about (u0, v0) (None: zero).

    ``ix, iy, it`` are the derivatives of (prev, cur warped by the initial flow).
    The smoothness term acts on the total flow u = u0 + du, so with
    it' = it - ix u0 - iy v0 the update is plain Horn-Schunck on u, started at u0:
    u <- avg(u) - ix (ix avg(u) + iy avg(v) + it') / (alpha^2 + eps + ix^2 + iy^2).
    Overwrites ``it``, ``u0`` and ``v0`` (the caller's scratch arrays).
    """
    offset = it
    if u0 is None or v0 is None:
        u, v = np.zeros_like(it), np.zeros_like(it)
    else:
        u, v = u0, v0
        offset -= cv2.multiply(ix, u)
        offset -= cv2.multiply(iy, v)
    gain = cv2.multiply(ix, ix)
    cv2.accumulateSquare(iy, gain)
    gain += np.float32(alpha2 + HS_EPSILON)
    np.divide(np.float32(-1.0), gain, out=gain)  # -1 / (alpha^2 + eps + ix^2 + iy^2)
    u_avg, v_avg, residual = np.empty_like(u), np.empty_like(u), np.empty_like(u)
    for _ in range(iterations):
        cv2.filter2D(u, -1, _HS_AVERAGE, dst=u_avg, borderType=_BORDER)
        cv2.filter2D(v, -1, _HS_AVERAGE, dst=v_avg, borderType=_BORDER)
        np.copyto(residual, offset)
        cv2.accumulateProduct(ix, u_avg, residual)
        cv2.accumulateProduct(iy, v_avg, residual)
        residual *= gain
        cv2.accumulateProduct(ix, residual, u_avg)
        cv2.accumulateProduct(iy, residual, v_avg)
        u, u_avg = u_avg, u
        v, v_avg = v_avg, v
    return u, v


def horn_schunck(
    prev: np.ndarray,
    cur: np.ndarray,
    *,
    alpha2: float,
    iterations: int = HS_ITERATIONS,
    levels: int = PYRAMID_LEVELS,
) -> np.ndarray:
    """Horn & Schunck optical flow (global regularisation), coarse to fine.

    Minimises sum (Ix u + Iy v + It)^2 + alpha^2 (|grad u|^2 + |grad v|^2) by
    Jacobi iterations (Horn & Schunck 1981), on a pyramid: at each level ``cur`` is
    warped by the flow upsampled from the coarser level and the iterations refine
    the total flow from there.

    Parameters
    ----------
    prev, cur : float32[H, W]
        Previous and current frames, gray levels.
    alpha2 : float
        Weight alpha^2 of the smoothness term, (gray level / pixel)^2, >= 0
        (Table 1: Normal(2, 1) truncated to [0, 100]). :data:`HS_EPSILON` is added
        to the denominator, so 0 is allowed.
    iterations : int
        Jacobi iterations per pyramid level (fixed: :data:`HS_ITERATIONS`).
    levels : int
        Pyramid levels (fixed: :data:`PYRAMID_LEVELS`; 1 gives plain single-scale
        Horn-Schunck). Images too small for a level get fewer.

    Returns
    -------
    float32[H, W, 2]
        Flow (u, v) in pixels per frame, ``cur(x + u, y + v) ~= prev(x, y)``.

    Notes
    -----
    Derivatives and the neighbour average are Horn & Schunck's (2x2x2 first
    differences; 3x3 average with weights 1/6 and 1/12, border replicated), so the
    value at pixel (x, y) is the flow at (x - 1/2, y - 1/2), a half-pixel shift
    that does not matter for translation or divergence. With ``levels=1`` the
    result equals ``pyoptflow.HornSchunck(prev, cur, alpha=sqrt(alpha2), Niter=
    iterations)`` away from the border (pyoptflow pads with zeros).

    References
    ----------
    B. K. P. Horn and B. G. Schunck, "Determining optical flow", Artificial
    Intelligence 17 (1981) 185-203.
    """
    prev, cur = as_pair(prev, cur)
    alpha2 = _check_nonnegative("alpha2", alpha2)
    iterations = _check_count("iterations", iterations, 0)
    levels = _check_count("levels", levels, 1)
    prev, cur, scale = rescale_pair(prev, cur)
    weight = alpha2 * scale * scale

    def solve(
        prev_l: np.ndarray,
        cur_l: np.ndarray,
        u0: np.ndarray | None,
        v0: np.ndarray | None,
        level: int,
    ) -> tuple[np.ndarray, np.ndarray]:
        warped = cur_l if u0 is None or v0 is None else warp(cur_l, u0, v0)
        ix, iy, it = _hs_derivatives(prev_l, warped)
        return _hs_iterate(ix, iy, it, u0, v0, alpha2=weight, iterations=iterations)

    with np.errstate(all="ignore"):  # degenerate input: the output guard cleans up
        return coarse_to_fine(prev, cur, solve, levels=levels)


# ---------------------------------------------------------------------------------------
# Lucas & Kanade


def _box_mean(image: np.ndarray, window: int, taps: np.ndarray) -> np.ndarray:
    """Mean over a window x window square (border replicated); window 1 is the identity.

    Odd windows up to 13 go through ``cv2.sepFilter2D`` with ``taps`` (``window``
    values 1/window), faster here than ``cv2.boxFilter`` on float32 (same result to
    rounding); the others through ``cv2.boxFilter``.
    """
    if window == 1:
        return image
    if window % 2 == 1 and window <= 13:
        return cv2.sepFilter2D(image, -1, taps, taps, borderType=_BORDER)
    return cv2.boxFilter(image, -1, (window, window), borderType=_BORDER)


def lucas_kanade(
    prev: np.ndarray,
    cur: np.ndarray,
    *,
    window: int,
    iterations: int = LK_ITERATIONS,
    levels: int = PYRAMID_LEVELS,
) -> np.ndarray:
    """Dense Lucas & Kanade optical flow (local least squares), coarse to fine.

    At every pixel the flow solves the 2x2 normal equations of the linearised
    brightness constancy over a ``window`` x ``window`` square:
    (S + eps I) w = b, with S the box-averaged structure tensor g g^T of ``prev``'s
    gradient g and b the box average of g (g . w_k + prev - cur warped by w_k),
    w_k the flow so far (zero at the coarsest level).

    Parameters
    ----------
    prev, cur : float32[H, W]
        Previous and current frames, gray levels.
    window : int
        Side of the integration window, pixels, 1..15 (Table 1: Uniform(1, 15)).
        Window 1 is degenerate (a rank-1 tensor): the Tikhonov term
        :data:`LK_EPSILON` makes it the normal flow, never NaN. An even window is
        centred half a pixel to the lower right.
    iterations : int
        Warps (Gauss-Newton steps) per pyramid level (fixed: :data:`LK_ITERATIONS`).
    levels : int
        Pyramid levels (fixed: :data:`PYRAMID_LEVELS`).

    Returns
    -------
    float32[H, W, 2]
        Flow (u, v) in pixels per frame, ``cur(x + u, y + v) ~= prev(x, y)``.

    Notes
    -----
    Gradients are 3x3 Sobel / 8 of ``prev`` (central differences smoothed across),
    computed once per level, so the tensor does not change with the warps. Solving
    for the total flow rather than an increment (the iterative LK of Le Besnerais &
    Champagnat 2005, as in ``skimage.registration.optical_flow_ilk``) lets the
    window average the previous estimate too, which keeps repeated warps stable.
    Flat regions give zero flow. Box averages are border replicated.

    References
    ----------
    B. D. Lucas and T. Kanade, "An iterative image registration technique with an
    application to stereo vision", DARPA Image Understanding Workshop (1981) 121-130.
    """
    prev, cur = as_pair(prev, cur)
    window = _check_count("window", window, 1, 15)
    iterations = _check_count("iterations", iterations, 1)
    levels = _check_count("levels", levels, 1)
    prev, cur, _ = rescale_pair(prev, cur)
    eps = np.float32(LK_EPSILON)  # in the rescaled units, so it never underflows
    taps = np.full(window, 1.0 / window, np.float32)

    def solve(
        prev_l: np.ndarray,
        cur_l: np.ndarray,
        u0: np.ndarray | None,
        v0: np.ndarray | None,
        level: int,
    ) -> tuple[np.ndarray, np.ndarray]:
        gx = cv2.Sobel(prev_l, cv2.CV_32F, 1, 0, ksize=3, scale=0.125, borderType=_BORDER)
        gy = cv2.Sobel(prev_l, cv2.CV_32F, 0, 1, ksize=3, scale=0.125, borderType=_BORDER)
        sxx = _box_mean(cv2.multiply(gx, gx), window, taps) + eps
        syy = _box_mean(cv2.multiply(gy, gy), window, taps) + eps
        sxy = _box_mean(cv2.multiply(gx, gy), window, taps)
        if window == 1:
            # rank 1: sxx syy = sxy^2 exactly, so det = eps (sxx + syy - eps), free of rounding
            det = sxx + syy
            det -= eps
            det *= eps
        else:
            det = sxx * syy
            det -= sxy * sxy
            # Mathematically det >= eps (sxx + syy - eps) > 0; the floor catches rounding.
            np.maximum(det, eps * (sxx + syy - eps), out=det)
        np.reciprocal(det, out=det)
        sxx *= det
        syy *= det
        sxy *= det
        u, v = u0, v0
        for _ in range(iterations):
            # b = box(g (g . u + prev - cur warped)): the windowed least squares for the
            # total flow (Le Besnerais & Champagnat 2005), not an increment, so the
            # window also averages the previous estimate and the iteration is stable.
            if u is None or v is None:
                residual = cv2.subtract(prev_l, cur_l)
            else:
                residual = cv2.subtract(prev_l, warp(cur_l, u, v))
                cv2.accumulateProduct(gx, u, residual)
                cv2.accumulateProduct(gy, v, residual)
            bx = _box_mean(cv2.multiply(gx, residual), window, taps)
            by = _box_mean(cv2.multiply(gy, residual), window, taps)
            # (u, v) = S^-1 b with S^-1 = [[syy, -sxy], [-sxy, sxx]] / det
            u = cv2.multiply(syy, bx)
            u -= sxy * by
            v = cv2.multiply(sxx, by)
            v -= sxy * bx
        if u is None or v is None:  # iterations >= 1, so never; keeps the types exact
            u, v = np.zeros_like(prev_l), np.zeros_like(prev_l)
        return u, v

    with np.errstate(all="ignore"):  # degenerate input: the output guard cleans up
        return coarse_to_fine(prev, cur, solve, levels=levels)


# ---------------------------------------------------------------------------------------
# Block matching


def block_matching(
    prev: np.ndarray, cur: np.ndarray, *, block: int = BM_BLOCK, search: int = BM_SEARCH
) -> np.ndarray:
    """Block-matching optical flow: sum of absolute differences over a search window.

    Works on the half-resolution images (one ``cv2.pyrDown``; full resolution when
    that would be smaller than 8 pixels). The image is cut into a grid of about
    ``block`` x ``block`` blocks; for every integer displacement within
    +-``search`` the mean absolute difference of each block of ``prev`` with the
    displaced ``cur`` is ``cv2.absdiff`` then an area resize to the grid; the best
    displacement (ties to the smallest) is refined to sub-pixel by a parabola
    through its neighbours' costs; the grid of vectors is interpolated bilinearly
    to every pixel.

    Parameters
    ----------
    prev, cur : float32[H, W]
        Previous and current frames, gray levels.
    block : int
        Block side, pixels of the working (half-resolution) image (fixed:
        :data:`BM_BLOCK`).
    search : int
        Search range, +-pixels of the working image (fixed: :data:`BM_SEARCH`).

    Returns
    -------
    float32[H, W, 2]
        Flow (u, v) in pixels per frame of the full image,
        ``cur(x + u, y + v) ~= prev(x, y)``; within +-2 ``search`` (+-``search``
        when working at full resolution).
    """
    prev, cur = as_pair(prev, cur)
    block = _check_count("block", block, 1)
    search = _check_count("search", search, 0)
    height, width = prev.shape
    factor = 2 if level_count(prev.shape, 2) == 2 else 1
    work_prev = cv2.pyrDown(prev) if factor == 2 else prev
    work_cur = cv2.pyrDown(cur) if factor == 2 else cur
    with np.errstate(all="ignore"):  # degenerate input: the output guard cleans up
        vectors = match_blocks(work_prev, work_cur, block=block, search=search)
    vectors *= np.float32(factor)
    u_full = cv2.resize(
        np.ascontiguousarray(vectors[..., 0]), (width, height), interpolation=cv2.INTER_LINEAR
    )
    v_full = cv2.resize(
        np.ascontiguousarray(vectors[..., 1]), (width, height), interpolation=cv2.INTER_LINEAR
    )
    return finite_flow(u_full, v_full)


# ---------------------------------------------------------------------------------------
# Projections


def _as_flow(flow: np.ndarray) -> np.ndarray:
    array = np.asarray(flow)
    if array.ndim != 3 or array.shape[2] != 2 or array.shape[0] < 1 or array.shape[1] < 1:
        raise ValueError(f"flow must have shape (H, W, 2), got {array.shape}")
    return array.astype(np.float32, copy=False)


def horizontal(flow: np.ndarray) -> np.ndarray:
    """Horizontal component u of a flow, float32[H, W], pixels per frame (right positive)."""
    return np.ascontiguousarray(_as_flow(flow)[..., 0])


def vertical(flow: np.ndarray) -> np.ndarray:
    """Vertical component v of a flow, float32[H, W], pixels per frame (down positive)."""
    return np.ascontiguousarray(_as_flow(flow)[..., 1])


def euclidean_norm(flow: np.ndarray) -> np.ndarray:
    """Euclidean norm sqrt(u^2 + v^2) of a flow, float32[H, W], pixels per frame.

    Plain numpy (correctly rounded whatever the memory alignment, unlike
    ``cv2.magnitude``, whose last bit depends on it).
    """
    flow = _as_flow(flow)
    u, v = flow[..., 0], flow[..., 1]
    norm = np.multiply(u, u)
    norm += np.multiply(v, v)
    return np.sqrt(norm, out=norm)


def manhattan_norm(flow: np.ndarray) -> np.ndarray:
    """Manhattan norm |u| + |v| of a flow, float32[H, W], pixels per frame."""
    flow = _as_flow(flow)
    return np.abs(flow[..., 0]) + np.abs(flow[..., 1])


def divergence(flow: np.ndarray) -> np.ndarray:
    """Divergence du/dx + dv/dy of a flow, float32[H, W], 1 / frame.

    Derivatives are 3x3 Sobel / 8 (central differences smoothed across, border
    replicated); a 5x5 Gaussian of :data:`TTC_SIGMA` pixels then smooths the sum.
    """
    flow = _as_flow(flow)
    u = np.ascontiguousarray(flow[..., 0])
    v = np.ascontiguousarray(flow[..., 1])
    div = cv2.Sobel(u, cv2.CV_32F, 1, 0, ksize=3, scale=0.125, borderType=_BORDER)
    div += cv2.Sobel(v, cv2.CV_32F, 0, 1, ksize=3, scale=0.125, borderType=_BORDER)
    return cv2.GaussianBlur(div, (5, 5), TTC_SIGMA, borderType=_BORDER)


def time_to_contact(flow: np.ndarray) -> np.ndarray:
    """Time to contact from the flow divergence, float32[H, W], frames.

    For a camera moving toward a fronto-parallel plane, the flow diverges from the
    focus of expansion with du/dx = dv/dy = 1 / TTC, so TTC = 2 / div
    (:func:`divergence`). Positive: approaching (expansion); negative: receding.

    Returns
    -------
    float32[H, W]
        2 / div, protected: where |div| < 2 / :data:`TTC_LIMIT` (including 0) the
        value is +-TTC_LIMIT with the sign of div (+ for 0), so the output always
        lies in [-TTC_LIMIT, TTC_LIMIT] and is finite.
    """
    div = divergence(flow)
    cv2.patchNaNs(div, 0.0)
    div += np.float32(0.0)  # -0.0 becomes +0.0, so 2 / 0 is +inf, clipped to +TTC_LIMIT
    with np.errstate(divide="ignore"):
        ttc = np.divide(np.float32(2.0), div, out=div)
    return np.clip(ttc, -TTC_LIMIT, TTC_LIMIT, out=ttc)
