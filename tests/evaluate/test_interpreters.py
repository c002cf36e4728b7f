"""Batched and streaming interpreters: one meaning, on every primitive and random programs."""

from __future__ import annotations

import numpy as np
import pytest

from imitgp.data.camera import Camera
from imitgp.data.reader import Clip
from imitgp.evaluate import Controller, clip_context, run_batched
from imitgp.program.random import random_program
from imitgp.program.tree import Program, node
from imitgp.kinds import Kind, Window
import imitgp.vision  # noqa: F401  (registers the built-in primitives)
from imitgp.registry import primitives as all_primitives

# Agreement: both interpreters call the same functions in the same order; only
# float summation order could differ, so commands agree to 1e-6 relative.
RTOL, ATOL = 1e-6, 1e-6


def synthetic_clip(frames: int = 8, width: int = 48, height: int = 24, seed: int = 0) -> Clip:
    rng = np.random.default_rng(seed)
    base = rng.uniform(0, 255, (height, width * 2)).astype(np.float32)
    import cv2

    base = cv2.GaussianBlur(base, (0, 0), 2.0)
    images = np.stack([np.clip(base[:, i:i + width], 0, 255).astype(np.uint8) for i in range(frames)])
    stamps = np.arange(frames, dtype=np.int64) * 100_000_000
    pose = np.stack([np.arange(frames) * 0.02, np.zeros(frames), np.arange(frames) * 0.03], axis=1)
    goal = np.tile([2.0, 0.5], (frames, 1))
    return Clip("syn", images, stamps, np.full(frames, 30.0), np.linspace(-10, 10, frames),
                Camera.from_hfov(width, height, 90.0), pose, goal)


def stream(program: Program, clip: Clip) -> np.ndarray:
    ctx = clip_context(clip)
    controller = Controller(program, clip.camera)
    out = []
    for t in range(len(clip)):
        target = (ctx.target_distance[t], ctx.target_direction[t])
        out.append(controller.step(clip.frames[t], float(ctx.dt[t]), float(ctx.rotation[t]), target))
    assert controller.faults == 0, controller.last_error
    return np.asarray(out)


def program_using(name: str) -> Program:
    """The smallest command program that runs primitive ``name``."""
    spec = all_primitives()[name]
    rng = np.random.default_rng(1)
    params = spec.sample_params(rng)
    image = node("videoImage")
    windows = (Window(0.0, 0.4, 0.1, 0.9, "-", 0.7), Window(0.2, 0.5, 0.0, 1.0, "+", 0.05))

    def integrate(img):
        return node("windowsIntegralCompute", img, alpha0=3.0, windows=windows)

    def real_of(kind):
        if kind is Kind.IMAGE:
            return integrate(node("gaussian", image, sigma=1.5))
        if kind is Kind.REAL:
            return node("targetDirection")
        return node("scalarThreshold", node("targetDistance"), level=100.0)

    inputs = []
    for kind in spec.inputs:
        if kind is Kind.IMAGE:
            inputs.append(node("gaussian", image, sigma=1.5))
        elif kind is Kind.FLOW:
            inputs.append(node("lucasKanade", image, window=5))
        elif kind is Kind.REAL:
            inputs.append(integrate(node("sobel", image, orientation="V")))
        else:
            inputs.append(node("scalarThreshold", node("targetDistance"), level=100.0))
    this = node(name, *inputs, **params)
    if spec.returns is Kind.COMMAND:
        return Program("command", {"command": this})
    if spec.returns is Kind.IMAGE:
        yaw = integrate(this)
    elif spec.returns is Kind.FLOW:
        yaw = integrate(node("euclideanNorm", this))
    elif spec.returns is Kind.BOOL:
        yaw = node("ifThenElse", node("scalarConstant", value=0.0), node("scalarConstant", value=1.0),
                   node("scalarConstant", value=5.0), node("scalarConstant", value=-5.0))
        yaw = node("ifThenElse", node("add", node("scalarConstant", value=0.0),
                                      node("scalarConstant", value=0.0)),
                   node("scalarConstant", value=0.5), real_of(Kind.REAL), yaw)
        # make the BOOL matter: not(x) chooses between two series
        yaw = node("multiply", yaw, node("scalarConstant", value=1.0))
        return Program("restricted", {"detection": this if name != "not" else node(
            "not", node("scalarThreshold", node("targetDistance"), level=100.0)),
            "command": node("directMove", node("scalarConstant", value=10.0), yaw)},
            params={"goal_speed": 20.0, "goal_gain": 1.0})
    else:
        yaw = this
    return Program("command", {"command": node("directMove", node("scalarConstant", value=30.0), yaw)})


PRIMITIVES = [name for name in sorted(all_primitives()) if name != "previouslyFilteredImage"]


@pytest.mark.parametrize("name", PRIMITIVES)
def test_every_primitive_means_the_same_in_both_interpreters(name):
    clip = synthetic_clip()
    program = program_using(name)
    assert any(n.op == name for _, n in program.nodes())
    batched = run_batched(program, clip_context(clip))
    assert batched.valid, batched.error
    streamed = stream(program, clip)
    np.testing.assert_allclose(streamed[:, 0], batched.forward, rtol=RTOL, atol=ATOL)
    np.testing.assert_allclose(streamed[:, 1], batched.yaw, rtol=RTOL, atol=ATOL)


def test_previously_filtered_image_in_the_restricted_structure():
    clip = synthetic_clip()
    windows = (Window(0.0, 0.4, 0.1, 0.9, "-", 0.7),)
    detection = node("scalarThreshold", node("windowsIntegralCompute", node("laplacian", node("videoImage")),
                                             alpha0=0.0, windows=windows), level=0.0)
    command = node("directMove", node("scalarConstant", value=10.0),
                   node("windowsIntegralCompute", node("threshold", node("previouslyFilteredImage"), level=3.0),
                        alpha0=1.0, windows=windows))
    program = Program("restricted", {"detection": detection, "command": command},
                      params={"goal_speed": 25.0, "goal_gain": 0.5})
    batched = run_batched(program, clip_context(clip), keep=True)
    assert batched.valid, batched.error
    np.testing.assert_allclose(stream(program, clip), np.stack([batched.forward, batched.yaw], 1), rtol=RTOL)
    obstacle = batched.outputs["detection/scalarThreshold"]
    np.testing.assert_allclose(batched.forward[~obstacle], 25.0)
    np.testing.assert_allclose(batched.forward[obstacle], 10.0)


def test_random_programs_mean_the_same_in_both_interpreters():
    clip = synthetic_clip(frames=6)
    rng = np.random.default_rng(11)
    checked = 0
    for _ in range(25):
        program = random_program(rng, max_depth=6, extensions=True)
        batched = run_batched(program, clip_context(clip))
        streamed = stream_lenient(program, clip)
        if not batched.valid:
            continue  # a program that is invalid in batch gives the safe command when streamed
        checked += 1
        np.testing.assert_allclose(streamed, np.stack([batched.forward, batched.yaw], 1), rtol=1e-5, atol=1e-4)
    assert checked >= 15


def stream_lenient(program: Program, clip: Clip) -> np.ndarray:
    ctx = clip_context(clip)
    controller = Controller(program, clip.camera)
    return np.asarray([controller.step(clip.frames[t], float(ctx.dt[t]), float(ctx.rotation[t]),
                                       (ctx.target_distance[t], ctx.target_direction[t]))
                       for t in range(len(clip))])


def test_keep_gives_every_nodes_output_per_frame():
    clip = synthetic_clip(frames=5)
    program = program_using("temporalDiff")
    result = run_batched(program, clip_context(clip), keep=True)
    paths = {path for path, _ in program.nodes()}
    assert set(result.outputs) == paths
    image = next(v for p, v in result.outputs.items() if p.endswith("temporalDiff"))
    assert len(image) == 5 and image[0].shape == (24, 48)
    np.testing.assert_array_equal(image[0], 0.0)  # the first frame's previous is itself


def test_non_finite_values_make_the_program_invalid_and_nothing_raises():
    clip = synthetic_clip(frames=4)
    huge = node("multiply", node("scalarConstant", value=1e300), node("scalarConstant", value=1e300))
    program = Program("command", {"command": node("directMove", node("scalarConstant", value=1.0), huge)})
    result = run_batched(program, clip_context(clip))
    assert not result.valid and "non-finite value on frame 0" in result.error
    assert "command/directMove/1_multiply" in result.error
    assert np.isnan(result.yaw).all()
    controller = Controller(program, clip.camera)
    assert controller.step(clip.frames[0]) == (0.0, 0.0) and controller.faults == 1


def test_subtree_cache_keeps_filtered_image_subtrees_apart():
    from imitgp.evaluate.imitation import Imitation

    clip = synthetic_clip(frames=5)
    windows = (Window(0.0, 0.4, 0.1, 0.9, "-", 0.7),)
    command = node("directMove", node("scalarConstant", value=10.0),
                   node("windowsIntegralCompute", node("previouslyFilteredImage"), alpha0=0.0, windows=windows))

    def program(filter_node):
        detection = node("scalarThreshold", node("windowsIntegralCompute", filter_node, alpha0=0.0,
                                                 windows=windows), level=-1e9)  # always an obstacle
        return Program("restricted", {"detection": detection, "command": command},
                       params={"goal_speed": 25.0, "goal_gain": 0.5})

    a = program(node("laplacian", node("videoImage")))
    b = program(node("sobel", node("videoImage"), orientation="V"))
    fresh = Imitation([clip])(b).objectives["Y"]
    shared = Imitation([clip])
    shared(a)
    assert shared(b).objectives["Y"] == fresh  # the command subtree's value depends on b's detection tree


def test_window_integrals_reading_one_image_share_its_integral_images(monkeypatch):
    import cv2

    from imitgp.evaluate.batched import run_programs
    from imitgp.vision.integral import integral_tables, table_features, window_features

    clip = synthetic_clip(frames=5)
    frames = [f.astype(np.float32) for f in clip.frames]
    windows = (Window(0.05, 0.4, 0.1, 0.9, "-", 0.7), Window(0.2, 0.5, 0.0, 0.3, "+", 0.05))
    # the clip's features from the tables are the per-frame features to the last bit
    assert np.array_equal(table_features(integral_tables(frames), windows=windows),
                          np.stack([window_features(f, windows=windows) for f in frames]))

    def windows_on(image, alpha0):
        return node("windowsIntegralCompute", image, alpha0=alpha0, windows=windows[:1] if alpha0 > 0 else windows)

    blurred = node("gaussian", node("videoImage"), sigma=1.5)
    programs = [Program("command", {"command": node("directMove", windows_on(node("videoImage"), 1.0),
                                                    windows_on(blurred, -1.0))}),
                Program("command", {"command": node("directMove", windows_on(node("videoImage"), -2.0),
                                                    windows_on(blurred, 2.0))})]
    expected = [run_batched(p, clip_context(clip)) for p in programs]
    calls = []
    real = cv2.integral
    monkeypatch.setattr(cv2, "integral", lambda *a, **k: calls.append(1) or real(*a, **k))
    shared = run_programs(programs, clip_context(clip))
    # four window integrals, two distinct inputs: each input's integral images once per frame
    assert len(calls) == 2 * len(clip)
    for mine, alone in zip(shared, expected):
        assert np.array_equal(mine.forward, alone.forward) and np.array_equal(mine.yaw, alone.yaw)
