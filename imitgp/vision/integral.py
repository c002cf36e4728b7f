"""Window integrals, IMAGE -> REAL: formula (1) of the paper (sec. 3.2).

R = alpha_0 + sum_i alpha_i mu_i, with mu_i = mu_Li + mu_Ri or mu_Li - mu_Ri, the
means of the pixels of window pair i: a window on the left half and its mirror
on the right. Coordinates are relative to the image size, so a pair applies to a
subsampled image too. Means come from one integral image per frame; on a whole clip
(the batched interpreter) the integral images of an input are computed once and shared
by every window integral reading it.

The output is linear in alpha_0 and the alpha_i (:class:`~imitgp.registry.Linear`):
the features are the mu_i, which depend on the windows' bounds and operators only,
so fitness can fit the coefficients by least squares and cache the features.

``symmetricWindowsIntegral`` (beyond the paper) is formula (1) with every pair summed: a
value that an image and its mirror share (the ``restricted-detection-symmetric`` grammar).
"""

from __future__ import annotations

import dataclasses
import json
import math
from typing import Annotated

import cv2
import numpy as np

from imitgp.kinds import Kind, Uniform, Window, WindowPairs
from imitgp.registry import Image, Linear, primitive

ALPHA0 = Uniform(-180.0, 180.0)


def window_bounds(window: Window, width: int, height: int) -> tuple[tuple[int, int, int, int], tuple[int, int, int, int]]:
    """Pixel bounds ``(x0, x1, y0, y1)`` (half-open) of the left window and its mirror.

    A window covers the pixels whose span meets its relative range, and at least one
    pixel in each direction.
    """
    lo_x, hi_x = sorted((window.x1, window.x2))
    lo_y, hi_y = sorted((window.y1, window.y2))
    x0 = min(int(math.floor(lo_x * width)), width - 1)
    x1 = max(x0 + 1, min(int(math.ceil(hi_x * width)), width))
    y0 = min(int(math.floor(lo_y * height)), height - 1)
    y1 = max(y0 + 1, min(int(math.ceil(hi_y * height)), height))
    return (x0, x1, y0, y1), (width - x1, width - x0, y0, y1)


def _mean(table: np.ndarray, bounds: tuple[int, int, int, int]) -> float:
    x0, x1, y0, y1 = bounds
    total = table[y1, x1] - table[y0, x1] - table[y1, x0] + table[y0, x0]
    return float(total) / ((x1 - x0) * (y1 - y0))


def window_features(image: np.ndarray, *, windows: tuple[Window, ...], **_: object) -> np.ndarray:
    """mu_i = mu_Li + mu_Ri or mu_Li - mu_Ri of every window pair, ``float64[n]``."""
    height, width = image.shape[:2]
    table = cv2.integral(image, sdepth=cv2.CV_64F)
    out = np.empty(len(windows))
    for i, window in enumerate(windows):
        left, right = window_bounds(window, width, height)
        mu_left, mu_right = _mean(table, left), _mean(table, right)
        out[i] = mu_left + mu_right if window.sign == "+" else mu_left - mu_right
    return out


def integral_tables(frames) -> np.ndarray:
    """The integral images of a clip's frames, ``float64[T, H + 1, W + 1]``."""
    return np.stack([cv2.integral(frame, sdepth=cv2.CV_64F) for frame in frames])


def table_features(tables: np.ndarray, *, windows: tuple[Window, ...], **_: object) -> np.ndarray:
    """:func:`window_features` of every frame at once from :func:`integral_tables`, ``float64[T, n]``
    (the same operations in the same order: equal to the last bit)."""
    height, width = tables.shape[1] - 1, tables.shape[2] - 1
    out = np.empty((tables.shape[0], len(windows)))
    for i, window in enumerate(windows):
        means = []
        for x0, x1, y0, y1 in window_bounds(window, width, height):
            total = tables[:, y1, x1] - tables[:, y0, x1] - tables[:, y1, x0] + tables[:, y0, x0]
            means.append(total / ((x1 - x0) * (y1 - y0)))
        out[:, i] = means[0] + means[1] if window.sign == "+" else means[0] - means[1]
    return out


def _feature_key(params) -> str:
    return json.dumps([[w.x1, w.x2, w.y1, w.y2, w.sign] for w in params["windows"]])


def _coefficients(params) -> tuple[float, np.ndarray]:
    return params["alpha0"], np.array([w.alpha for w in params["windows"]], np.float64)


def _with_coefficients(params, intercept: float, coefficients) -> dict:
    windows = tuple(dataclasses.replace(w, alpha=float(c)) for w, c in zip(params["windows"], coefficients))
    return {**params, "alpha0": float(min(max(intercept, ALPHA0.lo), ALPHA0.hi)), "windows": windows}


def _integral(image: np.ndarray, alpha0: float, windows: tuple[Window, ...]) -> float:
    return float(Linear.combine(alpha0, [w.alpha for w in windows], window_features(image, windows=windows)))


WINDOWS_LINEAR = Linear(features=window_features, feature_key=_feature_key, coefficients=_coefficients,
                        with_coefficients=_with_coefficients, table=integral_tables, table_features=table_features)


@primitive(returns=Kind.REAL, symbol="REAL", linear=WINDOWS_LINEAR, integrates_windows=True)
def windowsIntegralCompute(
    image: Image,
    *,
    alpha0: Annotated[float, ALPHA0],
    windows: Annotated[tuple, WindowPairs()],
) -> float:
    """Linear combination of mirrored window means, formula (1): alpha_0 + sum alpha_i (mu_L +- mu_R)."""
    return _integral(image, alpha0, windows)


@primitive(returns=Kind.REAL, symbol="REAL", linear=WINDOWS_LINEAR, integrates_windows=True, extension=True)
def symmetricWindowsIntegral(
    image: Image,
    *,
    alpha0: Annotated[float, ALPHA0],
    windows: Annotated[tuple, WindowPairs(signs=("+",))],
) -> float:
    """Formula (1) with every pair summed, alpha_0 + sum alpha_i (mu_L + mu_R) (beyond the paper).

    An image and its mirror give the same value. A detector reading an input that a mirror
    leaves unchanged (the camera image, gaussian, laplacian, threshold, sobel H, the flow's
    norms, time to contact) therefore answers alike for an obstacle ahead, left or right, and
    cannot be a left-right difference, which is zero for an obstacle straight ahead. Inputs
    that a mirror negates (sobel V, horizontalProjection) or turns (an oblique gabor) still can
    be (docs/evolution.md).
    """
    return _integral(image, alpha0, windows)
