"""Least-squares fitting in an evaluation: terms, coefficients, scaling, out-of-fold scores."""

from __future__ import annotations

import numpy as np
import pytest

from imitgp.data import Camera
from imitgp.data.reader import Clip
from imitgp.evaluate import Controller, clip_context, run_batched
from imitgp.evaluate.imitation import Imitation
from imitgp.evaluate.fitting import FitOptions, linear_terms, moving_mean
from imitgp.program.tree import Program, node
from imitgp.kinds import Window
from imitgp.vision.integral import window_features

LEFT = (Window(0.0, 0.5, 0.0, 1.0, "-", 1.0),)  # left half minus right half


def balance_clips(count: int = 6, frames: int = 12, *, gain: float = 0.4, offset: float = 3.0,
                  noise: float = 0.0, seed: int = 0) -> list[Clip]:
    """Clips whose yaw is gain * (left - right brightness) + offset (deg/s)."""
    rng = np.random.default_rng(seed)
    clips = []
    for c in range(count):
        left, right = rng.uniform(40, 200, 2)
        images, yaws = [], []
        for _ in range(frames):
            left, right = np.clip(left + rng.normal(0, 8), 0, 255), np.clip(right + rng.normal(0, 8), 0, 255)
            image = np.empty((8, 16), np.uint8)
            image[:, :8], image[:, 8:] = round(left), round(right)
            images.append(image)
            yaws.append(gain * (float(image[:, :8].mean()) - float(image[:, 8:].mean())) + offset
                        + rng.normal(0, noise))
        stamps = np.arange(frames, dtype=np.int64) * 100_000_000
        clips.append(Clip(f"b{c}", np.stack(images), stamps, np.full(frames, 30.0), np.asarray(yaws),
                          Camera.from_hfov(16, 8, 90.0)))
    return clips


def program(yaw_tree, forward=None) -> Program:
    forward = forward if forward is not None else node("scalarConstant", value=12.0)
    return Program("command", {"command": node("directMove", forward, yaw_tree)})


def window(image=None, alpha=0.01, alpha0=50.0, windows=LEFT):
    windows = tuple(Window(w.x1, w.x2, w.y1, w.y2, w.sign, alpha) for w in windows)
    return node("windowsIntegralCompute", image or node("videoImage"), alpha0=alpha0, windows=windows)


def test_terms_follow_add_subtract_and_temporal_means():
    a, b, c = window(alpha0=1.0), window(alpha0=2.0), window(alpha0=3.0)
    tree = program(node("add", a, node("subtract", node("scalarConstant", value=4.0),
                                        node("temporalRegularize", b, n=3)))).trees["command"]
    tree = node("directMove", node("divide", c, node("scalarConstant", value=2.0)), tree.children[1])
    yaw, forward = linear_terms(tree, 1), linear_terms(tree, 0)
    assert [(t.path, t.sign, t.smoothing) for t in yaw] == [((1, 0), 1.0, ()), ((1, 1, 1, 0), -1.0, (3,))]
    assert forward == []  # a divide is not linear in its input's coefficients


def test_moving_mean_is_temporal_regularize():
    values = np.arange(10.0)[:, None] * np.array([[1.0, -2.0]])
    expected = np.stack([[np.mean(values[max(0, t - 2):t + 1, k]) for k in range(2)] for t in range(10)])
    np.testing.assert_allclose(moving_mean(values, 3), expected)


def test_coefficients_fitted_recover_a_linear_law():
    clips = balance_clips()
    fitness = Imitation(clips, fit=FitOptions(coefficients=True, folds=0))
    unfitted = fitness(program(window(alpha=-3.0, alpha0=120.0)))
    fitted = fitness(program(window(alpha=-3.0, alpha0=120.0)), fit=True)
    assert unfitted.objectives["Y"] > 100 and fitted.objectives["Y"] < 0.2  # a light ridge penalty: nearly exact
    tree = Program.from_json(fitted.program).trees["command"].children[1]
    assert tree.params["windows"][0].alpha == pytest.approx(0.4, rel=1e-2)
    assert tree.params["alpha0"] == pytest.approx(3.0, abs=0.3)
    assert fitted.objectives["F"] == pytest.approx(unfitted.objectives["F"])  # the forward constant has no terms to fit


def test_scaling_fits_slope_and_offset_and_shows_them():
    clips = balance_clips(gain=0.4, offset=3.0)
    fitness = Imitation(clips, fit=FitOptions(scaling=True, folds=0))
    # yaw tree = 2 x (L - R) + 10, so the truth is 0.2 x tree + 1
    fitted = fitness(program(window(alpha=2.0, alpha0=10.0)), fit=True)
    kept = Program.from_json(fitted.program)
    slope, offset = kept.scaling["yaw"]
    assert slope == pytest.approx(0.2, rel=1e-6) and offset == pytest.approx(1.0, abs=1e-6)
    assert kept.scaling["forward"] == (0.0, pytest.approx(30.0))  # a constant output: the mean
    assert fitted.objectives["Y"] < 1e-6 and "yaw = 0.2 x tree + 1" in kept.pretty()
    # the stored program scores the same without fitting anything
    assert Imitation(clips)(kept).objectives["Y"] == pytest.approx(fitted.objectives["Y"], abs=1e-9)


def test_an_alpha0_past_its_range_is_taken_by_the_scaling():
    clips = balance_clips(offset=500.0)  # far beyond alpha0's [-180, 180]
    fitness = Imitation(clips, fit=FitOptions(coefficients=True, scaling=True, folds=0))
    fitted = fitness(program(window()), fit=True)
    kept = Program.from_json(fitted.program)
    assert kept.trees["command"].children[1].params["alpha0"] == 180.0
    assert kept.scaling["yaw"][1] == pytest.approx(320.0, rel=1e-2)
    assert fitted.objectives["Y"] < 0.2


def test_out_of_fold_scores_are_honest_about_noise():
    clips = balance_clips(count=8, noise=4.0, seed=2)
    noise_feature = node("windowsIntegralCompute", node("videoImage"), alpha0=0.0,
                         windows=(Window(0.1, 0.2, 0.0, 0.5, "+", 1.0), Window(0.3, 0.4, 0.5, 1.0, "+", 1.0)))
    candidate = program(node("add", window(), noise_feature))
    in_sample = Imitation(clips, fit=FitOptions(coefficients=True, scaling=True, folds=0))
    out_of_fold = Imitation(clips, fit=FitOptions(coefficients=True, scaling=True, folds=4))
    a, b = in_sample(candidate, fit=True), out_of_fold(candidate, fit=True)
    assert b.objectives["Y"] > a.objectives["Y"]  # held-out clips are predicted worse than the clips a fit saw
    # the program kept is the fit on every clip: in sample it does better than its score
    assert Imitation(clips)(Program.from_json(b.program)).objectives["Y"] < b.objectives["Y"]


def test_an_unrelated_output_stays_the_training_mean():
    clips = balance_clips(count=8, noise=1.0, seed=5)
    rng = np.random.default_rng(0)
    for clip in clips:  # forward speed: noise around 30, unrelated to the images
        clip.forward_cmps[:] = 30.0 + rng.normal(0, 0.5, len(clip))
    forward = node("windowsIntegralCompute", node("videoImage"), alpha0=0.0,
                   windows=(Window(0.1, 0.3, 0.0, 1.0, "+", 1.0),))
    fitted = Imitation(clips, fit=FitOptions(coefficients=True, scaling=True, folds=4))(
        program(window(), forward=forward), fit=True)
    kept = Program.from_json(fitted.program).trees["command"].children[0]
    # one standard error: no consistent gain on held-out clips, so the constant
    assert kept.params["windows"][0].alpha == 0.0


def _slowdown_clips(seed: int = 3) -> list[Clip]:
    """The corridor's forward speed in miniature: 30 cm/s and a wandering hand on most clips,
    whose left half differs in brightness from clip to clip for reasons unrelated to speed;
    on the first two a slowdown that the left half's brightness tells."""
    rng = np.random.default_rng(seed)
    clips = []
    for c in range(8):
        level = 120.0 if c < 2 else rng.uniform(105, 135)
        left = np.clip(level + np.cumsum(rng.normal(0, 15 if c < 2 else 1, 20)), 0, 255).round()
        images = np.full((20, 8, 16), 100, np.uint8)
        images[:, :, :8] = left[:, None, None]
        forward = 30.0 - 0.3 * (left - 120.0) if c < 2 else 30.0 + rng.normal(0, 0.4, 20)
        clips.append(Clip(f"s{c}", images, np.arange(20, dtype=np.int64) * 100_000_000, forward,
                          np.zeros(20), Camera.from_hfov(16, 8, 90.0)))
    return clips


def _forward_slope(clips: list[Clip], shrinkage: str) -> float:
    """The forward scaling's slope fitted on ``clips`` for a program whose forward is the left
    half's brightness."""
    brightness = window(alpha=1.0, alpha0=0.0, windows=(Window(0.0, 0.5, 0.0, 1.0, "+", 1.0),))
    forward = node("divide", brightness, node("scalarConstant", value=1.0))  # not a linear term: only scaling
    fitness = Imitation(clips, fit=FitOptions(scaling=True, folds=8, shrinkage=shrinkage))
    return Program.from_json(fitness(program(window(), forward=forward), fit=True).program).scaling["forward"][0]


def test_shrinkage_pulls_a_line_that_helps_few_clips_toward_the_mean():
    clips = _slowdown_clips()
    full, shrunk = _forward_slope(clips, "none"), _forward_slope(clips, "median")
    assert full < -0.2  # the least-squares line follows the two slowdowns
    assert full * 0.5 <= shrunk <= 0.0  # the typical clip has no slowdown: at most half the line kept
    # the scores follow: on the clips without a slowdown the shrunk program errs less
    straight = clips[2:]
    brightness = window(alpha=1.0, alpha0=0.0, windows=(Window(0.0, 0.5, 0.0, 1.0, "+", 1.0),))
    tree = node("divide", brightness, node("scalarConstant", value=1.0))
    errors = []
    for rule in ("none", "median"):
        fitted = Imitation(clips, fit=FitOptions(scaling=True, folds=8, shrinkage=rule))(
            program(window(), forward=tree), fit=True)
        errors.append(Imitation(straight)(Program.from_json(fitted.program)).objectives["F"])
    assert errors[1] < errors[0]


def test_shrinkage_keeps_a_line_that_helps_every_clip():
    clips = balance_clips(count=8, noise=1.0, seed=4)
    yaw = node("divide", window(alpha=2.0, alpha0=10.0), node("scalarConstant", value=1.0))
    for rule in ("median", "mean", "none"):
        fitted = Imitation(clips, fit=FitOptions(scaling=True, folds=4, shrinkage=rule))(program(yaw), fit=True)
        assert Program.from_json(fitted.program).scaling["yaw"][0] == pytest.approx(0.2, rel=0.05)


def test_shrinkage_needs_folds():
    clips = _slowdown_clips()
    brightness = window(alpha=1.0, alpha0=0.0, windows=(Window(0.0, 0.5, 0.0, 1.0, "+", 1.0),))
    forward = node("divide", brightness, node("scalarConstant", value=1.0))
    slopes = [Program.from_json(Imitation(clips, fit=FitOptions(scaling=True, folds=0, shrinkage=rule))(
        program(window(), forward=forward), fit=True).program).scaling["forward"][0] for rule in ("median", "none")]
    assert slopes[0] == slopes[1] != 0.0


def test_fitted_features_are_what_the_streaming_controller_computes():
    clips = balance_clips(count=3)
    fitted = Program.from_json(Imitation(clips, fit=FitOptions(coefficients=True, scaling=True))(
        program(node("add", window(node("gaussian", node("videoImage"), sigma=1.0)),
                     node("temporalRegularize", window(alpha0=0.0), n=2))), fit=True).program)
    clip = clips[0]
    batched = run_batched(fitted, clip_context(clip))
    controller = Controller(fitted, clip.camera)
    live = np.array([controller.step(frame, 0.1) for frame in clip.frames])
    np.testing.assert_array_equal(live[:, 1], batched.yaw)  # the same arithmetic, to the last bit
    np.testing.assert_array_equal(window_features(clip.frames[0].astype(np.float32), windows=LEFT),
                                  [float(clip.frames[0][:, :8].mean()) - float(clip.frames[0][:, 8:].mean())])
