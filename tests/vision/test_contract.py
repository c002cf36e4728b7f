"""One contract over every registered primitive: declared types, purity, determinism, finiteness."""

from __future__ import annotations

import numpy as np
import pytest

from imitgp.data.camera import Camera
from imitgp.kinds import Kind
import imitgp.vision  # noqa: F401  (registers the built-in primitives)
from imitgp.registry import primitives as all_primitives
from imitgp.registry import FrameContext

SHAPE = (24, 40)


def sample_input(kind: Kind, rng: np.random.Generator):
    if kind is Kind.IMAGE:
        return rng.uniform(0, 255, SHAPE).astype(np.float32)
    if kind is Kind.FLOW:
        return rng.normal(0, 2, (*SHAPE, 2)).astype(np.float32)
    if kind is Kind.REAL:
        return np.float64(rng.normal(0, 10))
    return np.bool_(rng.integers(2))


def frame_context(image) -> FrameContext:
    cam = Camera.from_hfov(SHAPE[1], SHAPE[0], 90.0)
    return FrameContext(image, 0.1, 0.02, 150.0, -12.0, cam.k, image, (SHAPE[1], SHAPE[0]))


def call(spec, inputs, params, ctx):
    extra = {"ctx": ctx} if spec.wants_ctx else {}
    if spec.mode == "terminal":
        return spec.fn(**params, ctx=ctx)
    if spec.mode == "pair":
        return spec.fn(inputs[0] * 0.9, inputs[0], **params, **extra)
    if spec.mode == "recurrent":
        state, _ = spec.fn(None, *inputs, **params, **extra)
        return spec.fn(state, *inputs, **params, **extra)[1]
    return spec.fn(*inputs, **params, **extra)


@pytest.mark.parametrize("name", sorted(all_primitives()))
def test_primitive_contract(name):
    spec = all_primitives()[name]
    rng = np.random.default_rng(5)
    assert spec.summary and spec.doc, "every primitive documents what it computes"
    for trial in range(3):
        params = spec.sample_params(rng)
        assert spec.check_params(params) is None, "sampled parameters are in range"
        inputs = [sample_input(kind, rng) for kind in spec.inputs]
        before = [np.copy(x) for x in inputs]
        ctx = frame_context(sample_input(Kind.IMAGE, rng))
        first = call(spec, inputs, params, ctx)
        second = call(spec, inputs, params, ctx)
        for x, y in zip(inputs, before):
            np.testing.assert_array_equal(x, y, err_msg="inputs must not be mutated")
        np.testing.assert_array_equal(np.asarray(first), np.asarray(second), err_msg="deterministic")
        value = np.asarray(first)
        if spec.returns is Kind.IMAGE:
            assert value.dtype == np.float32 and value.ndim == 2
        elif spec.returns is Kind.FLOW:
            assert value.dtype == np.float32 and value.shape == (*SHAPE, 2)
        elif spec.returns is Kind.COMMAND:
            assert value.shape == (2,)
        elif spec.returns is Kind.BOOL:
            assert value.dtype == bool and value.shape == ()
        else:
            assert value.shape == ()
        assert np.isfinite(value).all()
