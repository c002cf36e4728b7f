"""Turning node outputs into pictures (display ranges, flow colours and arrows, JPEG, tree
layout), and where they can be shown.

The pictures are pure numpy and OpenCV (no Rerun), so the rules the viewer follows are
testable alone:

* a float image is mapped to uint8 with one range per node and clip (robust percentiles
  of the whole clip, so brightness means the same on every frame); a signed image uses a
  range symmetric about 0, which shows as mid-gray;
* a flow is a colour image, hue = direction ``atan2(v, u)`` in image coordinates (y down:
  red right, yellow-green down, cyan left, violet up), value = magnitude, full at the
  clip's 99th percentile of magnitude; and arrows on a coarse grid;
* frames are JPEG-encoded only where that makes them markedly smaller.

And where the pictures can be shown (docs/viewer.md, "Without a display"): whether this
machine can open a viewer window at all, where the Rerun viewer executable is (beside the
running interpreter first, so a venv's viewer is found without the venv on PATH), and
:func:`start_viewer`, which starts it or says in a few words why it could not, so that the
commands fall back to the web viewer instead of failing. Only :func:`start_viewer` imports
Rerun, when it is called.
"""

from __future__ import annotations

import contextlib
import importlib.util
import os
import re
import shutil
import socket
import sys
import tempfile
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO

import cv2
import numpy as np

__all__ = [
    "DisplayRange",
    "busy_port",
    "display_range",
    "encode_jpeg",
    "flow_arrows",
    "flow_scale",
    "flow_to_rgb",
    "jpeg_helps",
    "no_display",
    "start_viewer",
    "to_uint8",
    "tree_layout",
    "viewer_executable",
    "without_viewer",
]

_PERCENTILE = 99.5  # of |x| (signed) or of x (unsigned): robust to a few hot pixels
_FLOW_PERCENTILE = 99.0
_SAMPLES = 200_000  # pixel values sampled per node and clip to find the range
_JPEG_GAIN = 0.7  # JPEG when it is below this fraction of the raw size
_ARROW_CELLS = 16  # flow arrows: about this many along the longer side
VIEWER_PORT = 9876  # Rerun's default: where RecordingStream.spawn looks for a viewer
_DISPLAY_VARIABLES = ("DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET")
_SETTLE_S = 0.5  # a viewer that cannot open its window exits this soon after binding its port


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


# -- where the viewer can show ---------------------------------------------------------------


def no_display(environ: Mapping[str, str] | None = None, *, platform: str | None = None) -> str | None:
    """Why no viewer window can open here, or None when one may.

    On Linux and other X11/Wayland systems a window needs one of ``DISPLAY``,
    ``WAYLAND_DISPLAY`` or ``WAYLAND_SOCKET`` (an SSH session without ``-X``, a container,
    a batch job have none); macOS and Windows always have a desktop to open it on.
    """
    environ = os.environ if environ is None else environ
    platform = sys.platform if platform is None else platform
    if platform == "darwin" or platform.startswith(("win", "cygwin")):
        return None
    if any(environ.get(name) for name in _DISPLAY_VARIABLES):
        return None
    return f"no display (none of {', '.join(_DISPLAY_VARIABLES)} is set)"


def viewer_executable() -> Path | None:
    """The Rerun viewer to spawn: beside the running interpreter, in ``rerun_cli``, or on PATH.

    The first is the ``rerun`` that ``pip install rerun-sdk`` put in the same ``bin`` (or
    ``Scripts``) folder as this Python, so a venv's viewer is found without the venv on
    PATH, and its version matches the SDK's. None when there is none of the three.
    """
    name = "rerun.exe" if os.name == "nt" else "rerun"
    beside = Path(sys.executable).parent / name if sys.executable else None
    if beside is not None and beside.is_file() and os.access(beside, os.X_OK):
        return beside
    spec = importlib.util.find_spec("rerun_cli")  # the binary the bin/rerun script runs
    if spec is not None and spec.origin:
        bundled = Path(spec.origin).parent / name
        if bundled.is_file() and os.access(bundled, os.X_OK):
            return bundled
    found = shutil.which(name)
    return Path(found) if found else None


def _listening(port: int) -> bool:
    """Whether something accepts TCP connections on ``127.0.0.1:port``."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.settimeout(0.5)
        return probe.connect_ex(("127.0.0.1", port)) == 0


def busy_port(*ports: int) -> int | None:
    """The first of ``ports`` that something listens on (so a server cannot bind it), or None."""
    for port in ports:
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
            probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # a port in TIME_WAIT is free
            try:
                probe.bind(("0.0.0.0", port))
            except OSError:
                return port
    return None


@contextlib.contextmanager
def _stderr_into(file: IO[bytes]) -> Iterator[None]:
    """File descriptor 2 (and so a child's stderr) into ``file`` for the block."""
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        os.dup2(file.fileno(), 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


def _last_error(log: str) -> str:
    """The gist of the last error a viewer printed: ``Failed to open connection to X server``.

    The text after the error line's last ``": "`` (Rust's error chain ends with the cause),
    up to its first full stop.
    """
    lines = [re.sub(r"\x1b\[[0-9;]*m", "", line).strip() for line in log.splitlines()]
    errors = [line for line in lines if "error" in line.lower()]
    if not errors:
        return ""
    gist = errors[-1].rsplit(": ", 1)[-1]
    return gist.split(". ", 1)[0][:200]  # "Adapter does not support ... R32Float. Check the guide at ..."


def start_viewer(*, port: int = VIEWER_PORT) -> str | None:
    """Start a Rerun viewer listening on ``port``; None when one listens there, else why not.

    A viewer already listening there (one the user started, or one forwarded with
    ``ssh -R``) is used as it is, as Rerun's own spawn would. Otherwise, when
    :func:`no_display` allows a window, the viewer of :func:`viewer_executable` is spawned
    (detached, its messages kept out of the terminal) and must still listen a moment
    later: one that cannot open its window exits at once. A later
    ``RecordingStream.spawn`` on the same port then connects to it.

    Returns
    -------
    str or None
        None when a viewer listens on ``port``; else the reason in a few words, e.g.
        ``"no display (none of DISPLAY, WAYLAND_DISPLAY, WAYLAND_SOCKET is set)"``.
    """
    if _listening(port):
        return None
    problem = no_display()
    if problem is not None:
        return problem
    executable = viewer_executable()
    if executable is None:
        return f"no Rerun viewer beside {sys.executable} nor on PATH"
    try:
        import rerun as rr
    except ImportError:
        from imitgp.errors import ImitgpError

        raise ImitgpError("the viewer needs rerun-sdk: pip install 'imitgp[viewer]'") from None
    with tempfile.TemporaryFile() as log:
        with _stderr_into(log):
            try:  # rr.spawn waits until the viewer listens, or gives up after a few seconds
                rr.spawn(port=port, connect=False, executable_path=str(executable),
                         recording=rr.RecordingStream("imitgp-viewer"))
            except (RuntimeError, OSError) as error:
                return f"the Rerun viewer {executable} did not start ({str(error).strip().splitlines()[0]})"
            up = _listening(port)
            if up:
                time.sleep(_SETTLE_S)
                up = _listening(port)
        if up:
            return None
        log.seek(0)
        detail = _last_error(log.read().decode(errors="replace"))
    return f"the Rerun viewer {executable} could not open a window" + (f" ({detail})" if detail else "")


def without_viewer(reason: str, *, url: str | None = None, rrd: Path | None = None,
                   ports: tuple[int, int] = (9090, VIEWER_PORT)) -> str:
    """The one line saying that no viewer window opens, why, and what was done instead.

    ``url``: the web viewer served instead (``ports``: its web and gRPC ports, to forward
    over SSH); ``rrd``: the recording written instead; neither: how to get a recording.
    """
    if url is not None:
        web, grpc = ports
        return (f"{reason}: serving the web viewer instead at {url} (Ctrl-C to stop; "
                f"over SSH forward ports {web} and {grpc}, see docs/viewer.md)")
    if rrd is not None:
        return f"{reason}: wrote {rrd} instead; open it with `rerun {rrd}` where there is a display"
    return f"{reason}: write a recording with --save FILE and open it with `rerun FILE` where there is a display"
