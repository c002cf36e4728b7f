"""Optical flow primitives (IMAGE -> FLOW) and their projections (FLOW -> IMAGE), sec. 3.2.

"The rotation movement is first eliminated": each flow primitive warps the
previous frame by the rotation between the two frames (``K R K^-1``, see
:func:`imitgp.vision.flow.derotate`) before estimating the flow, so what remains is
the translational flow that carries depth. The rotation comes from the frame
context (odometry, else estimated from the images, never a recorded command;
in closed loop the simulator; see :mod:`imitgp.evaluate.context`). The
intrinsics are rescaled to the size of the image the flow runs on, which may have
been subsampled upstream. The algorithms themselves live in
:mod:`imitgp.vision.flow`.
"""

from __future__ import annotations

import math
from typing import Annotated

import numpy as np

from imitgp.kinds import Kind, Normal, Uniform
from imitgp.vision import flow as _flow
from imitgp.registry import Flow, FrameContext, Image, primitive


def scaled_k(ctx: FrameContext, shape: tuple[int, ...]) -> np.ndarray:
    """The context's intrinsics for an image of ``shape`` (rows, cols)."""
    width, height = ctx.size
    sx, sy = shape[1] / width, shape[0] / height
    k = ctx.camera_k
    return np.array([[k[0, 0] * sx, 0.0, (k[0, 2] + 0.5) * sx - 0.5],
                     [0.0, k[1, 1] * sy, (k[1, 2] + 0.5) * sy - 0.5],
                     [0.0, 0.0, 1.0]])


def _derotated(previous: np.ndarray, image: np.ndarray, ctx: FrameContext) -> np.ndarray:
    if ctx.rotation == 0.0 or previous is image or not math.isfinite(ctx.rotation):
        return previous  # nothing to undo (a non-finite rotation is treated as none)
    return _flow.derotate(previous, k=scaled_k(ctx, image.shape), yaw_rad=ctx.rotation)


@primitive(returns=Kind.FLOW, symbol="OPTICAL_FLOW", mode="pair")
def hornSchunck(previous: np.ndarray, image: Image, *,
                alpha2: Annotated[float, Normal(2.0, 1.0, 0.0, 100.0)], ctx: FrameContext) -> np.ndarray:
    """Horn & Schunck optical flow (global regularisation of weight alpha^2), coarse to fine."""
    return _flow.horn_schunck(_derotated(previous, image, ctx), image, alpha2=alpha2)


@primitive(returns=Kind.FLOW, symbol="OPTICAL_FLOW", mode="pair")
def lucasKanade(previous: np.ndarray, image: Image, *,
                window: Annotated[int, Uniform(1, 15, unit="px", integer=True)],
                ctx: FrameContext) -> np.ndarray:
    """Lucas & Kanade optical flow (local least squares over a window), coarse to fine."""
    return _flow.lucas_kanade(_derotated(previous, image, ctx), image, window=window)


@primitive(returns=Kind.FLOW, symbol="OPTICAL_FLOW", mode="pair")
def blockMatching(previous: np.ndarray, image: Image, *, ctx: FrameContext) -> np.ndarray:
    """Block-matching optical flow (sum of absolute differences; fixed block and search sizes)."""
    return _flow.block_matching(_derotated(previous, image, ctx), image)


@primitive(returns=Kind.IMAGE, symbol="PROJECTION")
def horizontalProjection(flow: Flow) -> np.ndarray:
    """Horizontal component u of the flow (pixels per frame, right positive)."""
    return _flow.horizontal(flow)


@primitive(returns=Kind.IMAGE, symbol="PROJECTION")
def verticalProjection(flow: Flow) -> np.ndarray:
    """Vertical component v of the flow (pixels per frame, down positive)."""
    return _flow.vertical(flow)


@primitive(returns=Kind.IMAGE, symbol="PROJECTION")
def euclideanNorm(flow: Flow) -> np.ndarray:
    """Euclidean norm of the flow, sqrt(u^2 + v^2)."""
    return _flow.euclidean_norm(flow)


@primitive(returns=Kind.IMAGE, symbol="PROJECTION")
def manhattanNorm(flow: Flow) -> np.ndarray:
    """Manhattan norm of the flow, |u| + |v|."""
    return _flow.manhattan_norm(flow)


@primitive(returns=Kind.IMAGE, symbol="PROJECTION")
def timeToContact(flow: Flow) -> np.ndarray:
    """Time to contact (frames) from the flow divergence, 2 / div, protected and bounded."""
    return _flow.time_to_contact(flow)
