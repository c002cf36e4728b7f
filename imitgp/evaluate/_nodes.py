"""Applying one primitive: the per-mode rules both interpreters share.

The batched interpreter calls :func:`apply_clip` for a node on a whole clip; the
streaming one calls :func:`apply_step` for one frame. Both call the same primitive
functions in the same order with the same state, so they mean the same.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from imitgp.kinds import Kind
from imitgp.registry import FrameContext, Primitive

__all__ = ["apply_clip", "apply_step", "as_series"]


def as_series(values: list, kind: Kind) -> Any:
    """Per-frame results -> the clip representation of a kind."""
    if kind in (Kind.IMAGE, Kind.FLOW):
        return values
    if kind is Kind.BOOL:
        return np.asarray(values, bool)
    if kind is Kind.COMMAND:
        return np.asarray(values, np.float64).reshape(len(values), 2)
    return np.asarray(values, np.float64)


def apply_clip(spec: Primitive, params: dict, inputs: list, ctx: FrameContext, count: int,
               filtered: Any = None) -> Any:
    """The node's output over a clip of ``count`` frames (images as lists of frames)."""
    if spec.mode == "terminal":
        value = spec.fn(**params, ctx=ctx if filtered is None else _with_filtered(ctx, filtered))
        if spec.returns in (Kind.REAL, Kind.BOOL):
            return np.broadcast_to(value, (count,)).astype(np.float64 if spec.returns is Kind.REAL else bool)
        return value
    fn = spec.fn
    if spec.mode == "map" and not spec.per_frame:
        return fn(*inputs, **params)  # elementwise over the (T,) series
    wants_ctx = spec.wants_ctx
    out = []
    if spec.mode == "map":
        for t in range(count):
            extra = {"ctx": ctx.at(t)} if wants_ctx else {}
            out.append(fn(*[x[t] for x in inputs], **params, **extra))
    elif spec.mode == "pair":
        (series,) = inputs
        for t in range(count):
            extra = {"ctx": ctx.at(t)} if wants_ctx else {}
            out.append(fn(series[t - 1] if t else series[0], series[t], **params, **extra))
    else:  # recurrent
        state = None
        for t in range(count):
            extra = {"ctx": ctx.at(t)} if wants_ctx else {}
            state, value = fn(state, *[x[t] for x in inputs], **params, **extra)
            out.append(value)
    return as_series(out, spec.returns)


def apply_step(spec: Primitive, params: dict, inputs: list, ctx: FrameContext, state: dict, key: str) -> Any:
    """The node's output for one frame; ``state[key]`` holds what it carries over."""
    extra = {"ctx": ctx} if spec.wants_ctx else {}
    if spec.mode == "terminal":
        return spec.fn(**params, ctx=ctx)
    if spec.mode == "map":
        return spec.fn(*inputs, **params, **extra)
    if spec.mode == "pair":
        (current,) = inputs
        previous = state.get(key, current)
        state[key] = current
        return spec.fn(previous, current, **params, **extra)
    carried, value = spec.fn(state.get(key), *inputs, **params, **extra)
    state[key] = carried
    return value


def _with_filtered(ctx: FrameContext, filtered: Any) -> FrameContext:
    return FrameContext(ctx.image, ctx.dt, ctx.rotation, ctx.target_distance, ctx.target_direction,
                        ctx.camera_k, filtered, ctx.size)
