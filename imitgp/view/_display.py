"""Turning node outputs into pictures: display ranges, flow colours and arrows, JPEG, tree layout.

Pure numpy and OpenCV (no Rerun), so the rules the viewer follows are testable alone:

* a float image is mapped to uint8 with one range per node and clip (robust percentiles
  of the whole clip, so brightness means the same on every frame); a signed image uses a
  range symmetric about 0, which shows as mid-gray;
* a flow is a colour image, hue = direction ``atan2(v, u)`` in image coordinates (y down:
  red right, yellow-green down, cyan left, violet up), value = magnitude, full at the
  clip's 99th percentile of magnitude; and arrows on a coarse grid;
* frames are JPEG-encoded only where that makes them markedly smaller.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

__all__ = [
    "DisplayRange",
    "display_range",
    "encode_jpeg",
    "flow_arrows",
    "flow_scale",
    "flow_to_rgb",
    "jpeg_helps",
    "to_uint8",
    "tree_layout",
]

_PERCENTILE = 99.5  # of |x| (signed) or of x (unsigned): robust to a few hot pixels
_FLOW_PERCENTILE = 99.0
_SAMPLES = 200_000  # pixel values sampled per node and clip to find the range
_JPEG_GAIN = 0.7  # JPEG when it is below this fraction of the raw size
_ARROW_CELLS = 16  # flow arrows: about this many along the longer side


@dataclass(frozen=True)
class DisplayRange:
    """The values shown as black (``lo``) and white (``hi``); ``signed``: symmetric about 0."""

    lo: float
    hi: float
    signed: bool

    def describe(self) -> str:
        middle = ", 0 = mid-gray" if self.signed else ""
        return f"[{self.lo:.4g}, {self.hi:.4g}] -> 0..255{middle}"


def _sample(frames: Sequence[np.ndarray], limit: int = _SAMPLES) -> np.ndarray:
    """Up to ``limit`` finite values spread over the frames (every k-th frame and pixel)."""
    if not len(frames):
        return np.zeros(0, np.float32)
    per_frame = frames[0].size
    frame_step = max(1, len(frames) * per_frame // (4 * limit))  # a long clip: every k-th frame
    chosen = frames[::frame_step]
    pixel_step = max(1, len(chosen) * per_frame // limit)
    values = np.concatenate([np.asarray(f, np.float32).ravel()[::pixel_step] for f in chosen])
    return values[np.isfinite(values)]


def display_range(frames: Sequence[np.ndarray]) -> DisplayRange:
    """The range one node's images are shown with over a clip.

    Values of both signs: ``[-m, m]`` with ``m`` the 99.5th percentile of ``|x|``;
    otherwise the 0.5th to 99.5th percentiles. A flat image gets a range of width 1.
    """
    values = _sample(frames)
    if not values.size:
        return DisplayRange(0.0, 1.0, False)
    lo, hi = np.percentile(values, [100 - _PERCENTILE, _PERCENTILE])
    if lo < 0 < hi:
        m = float(np.percentile(np.abs(values), _PERCENTILE))
        m = m if m > 0 else 1.0
        return DisplayRange(-m, m, True)
    lo, hi = float(lo), float(hi)
    if not hi - lo > 1e-6 * max(1.0, abs(lo)):
        lo, hi = lo - 0.5, hi + 0.5
    return DisplayRange(lo, hi, False)


def to_uint8(frames: Sequence[np.ndarray], rng: DisplayRange) -> np.ndarray:
    """``uint8[T, H, W]``: ``rng.lo`` -> 0, ``rng.hi`` -> 255, clipped; non-finite -> 0."""
    scale = 255.0 / (rng.hi - rng.lo)
    out = np.empty((len(frames), *frames[0].shape[:2]), np.uint8)
    for i, frame in enumerate(frames):
        scaled = (np.asarray(frame, np.float32) - np.float32(rng.lo)) * np.float32(scale)
        np.clip(np.nan_to_num(scaled, nan=0.0, posinf=255.0, neginf=0.0), 0, 255, out=scaled)
        out[i] = scaled + 0.5
    return out


def flow_scale(flows: Sequence[np.ndarray]) -> float:
    """The magnitude (pixels per frame) shown at full brightness: a high percentile, > 0."""
    if not len(flows):
        return 1.0
    mags = [np.hypot(f[..., 0], f[..., 1]) for f in flows[:: max(1, len(flows) // 16)]]
    values = _sample(mags)
    scale = float(np.percentile(values, _FLOW_PERCENTILE)) if values.size else 0.0
    return scale if scale > 1e-6 else 1.0


def flow_to_rgb(flows: Sequence[np.ndarray], scale: float) -> np.ndarray:
    """``uint8[T, H, W, 3]`` RGB: hue = direction, saturation full, value = magnitude / scale."""
    height, width = flows[0].shape[:2]
    out = np.empty((len(flows), height, width, 3), np.uint8)
    hsv = np.empty((height, width, 3), np.uint8)
    hsv[..., 1] = 255
    for i, flow in enumerate(flows):
        u = np.nan_to_num(np.ascontiguousarray(flow[..., 0], np.float32))
        v = np.nan_to_num(np.ascontiguousarray(flow[..., 1], np.float32))
        magnitude, angle = cv2.cartToPolar(u, v, angleInDegrees=True)
        hsv[..., 0] = (angle * 0.5).astype(np.uint8) % 180
        hsv[..., 2] = np.clip(magnitude * (255.0 / scale), 0, 255).astype(np.uint8)
        out[i] = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)
    return out


def flow_arrows(flows: Sequence[np.ndarray], scale: float) -> tuple[np.ndarray, np.ndarray, float]:
    """Arrows on a grid: origins ``[N, 2]`` (pixel centres), vectors ``[T, N, 2]``, and the gain.

    The flow averaged over each grid cell, multiplied by ``gain`` so that a flow of
    ``scale`` pixels per frame draws as long as a cell.
    """
    height, width = flows[0].shape[:2]
    step = max(2, round(max(width, height) / _ARROW_CELLS))
    cols, rows = max(1, width // step), max(1, height // step)
    xs = (np.arange(cols) + 0.5) * (width / cols)
    ys = (np.arange(rows) + 0.5) * (height / rows)
    gx, gy = np.meshgrid(xs, ys)
    origins = np.stack([gx.ravel(), gy.ravel()], axis=1).astype(np.float32)
    gain = step / scale
    vectors = np.empty((len(flows), rows * cols, 2), np.float32)
    for i, flow in enumerate(flows):
        cell = cv2.resize(np.nan_to_num(np.asarray(flow, np.float32)), (cols, rows),
                          interpolation=cv2.INTER_AREA)
        vectors[i] = cell.reshape(-1, 2) * gain
    return origins, vectors, gain


def encode_jpeg(frames: np.ndarray, quality: int) -> list[bytes]:
    """JPEG bytes of each ``uint8`` frame (gray ``[T, H, W]`` or RGB ``[T, H, W, 3]``)."""
    params = [cv2.IMWRITE_JPEG_QUALITY, int(quality)]
    out = []
    for frame in frames:
        image = cv2.cvtColor(frame, cv2.COLOR_RGB2BGR) if frame.ndim == 3 else frame
        ok, data = cv2.imencode(".jpg", image, params)
        if not ok:  # pragma: no cover - OpenCV encodes any uint8 image
            raise ValueError("JPEG encoding failed")
        out.append(data.tobytes())
    return out


def jpeg_helps(blobs: Sequence[bytes], frames: np.ndarray) -> bool:
    """True when the JPEG frames take under 70 % of the raw bytes."""
    return sum(len(b) for b in blobs) < _JPEG_GAIN * frames.nbytes


def tree_layout(edges: Sequence[tuple[str, str]], roots: Sequence[str],
                *, dx: float = 180.0, dy: float = 90.0) -> dict[str, tuple[float, float]]:
    """Tidy positions for a forest: leaves side by side, parents above their children's middle."""
    children: dict[str, list[str]] = {}
    for parent, child in edges:
        children.setdefault(parent, []).append(child)
    positions: dict[str, tuple[float, float]] = {}
    next_leaf = 0.0

    def place(name: str, depth: int) -> float:
        nonlocal next_leaf
        kids = children.get(name, [])
        if not kids:
            x = next_leaf
            next_leaf += 1.0
        else:
            xs = [place(kid, depth + 1) for kid in kids]
            x = (xs[0] + xs[-1]) / 2.0
        positions[name] = (x * dx, depth * dy)
        return x

    for root in roots:
        place(root, 0)
        next_leaf += 0.5  # a gap between trees
    return positions
