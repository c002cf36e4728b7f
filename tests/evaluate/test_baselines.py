"""The baselines every score is shown beside: the constant predictor and ridge BC."""

from __future__ import annotations

import numpy as np
import pytest

from imitgp.data import Camera
from imitgp.data.reader import Clip
from imitgp.evaluate.baselines import RIDGE_PENALTIES, fit_baselines, ridge_size


def pixel_clips(count: int, frames: int = 20, seed: int = 0) -> list[Clip]:
    """Random 32x16 frames; yaw is a fixed linear function of their 16x8 block means."""
    rng = np.random.default_rng(seed)
    weights = np.random.default_rng(99).normal(0, 1, 128)
    clips = []
    for c in range(count):
        blocks = rng.uniform(0, 255, (frames, 8, 16))
        images = np.repeat(np.repeat(blocks, 2, axis=1), 2, axis=2).round().astype(np.uint8)
        yaw = (images[:, ::2, ::2].reshape(frames, -1) / 255.0) @ weights
        clips.append(Clip(f"p{c}", images, np.arange(frames, dtype=np.int64) * 100_000_000,
                          np.full(frames, 25.0) + rng.normal(0, 1, frames), yaw, Camera.from_hfov(32, 16, 90.0)))
    return clips


def test_the_constant_is_the_training_means():
    train = pixel_clips(4)
    fitted = fit_baselines(train)
    assert fitted.constant[0] == pytest.approx(np.mean([c.forward_cmps for c in train]))
    assert fitted.constant[1] == pytest.approx(np.mean([c.yaw_degps for c in train]))
    held = pixel_clips(2, seed=1)
    scores = fitted.scores(held)["constant"]
    expected = np.mean([np.sqrt(np.sum((c.yaw_degps - fitted.constant[1]) ** 2)) for c in held])
    assert scores["Y"] == pytest.approx(expected)


def test_ridge_learns_a_linear_law_of_pixels_the_constant_cannot():
    fitted = fit_baselines(pixel_clips(30))  # 600 frames for 128 pixels
    assert fitted.size == ridge_size(32, 16) == (16, 8) and fitted.penalty in RIDGE_PENALTIES
    scores = fitted.scores(pixel_clips(3, seed=7))
    assert scores["ridge"]["Y"] < 0.2 * scores["constant"]["Y"]
    # pooled per-frame RMSE: sqrt(sum of squares / frames)
    assert scores["ridge"]["rmse_yaw"] == pytest.approx(scores["ridge"]["Y"] / np.sqrt(20), rel=0.2)


def test_limits_clip_the_baselines_as_they_clip_programs():
    train = pixel_clips(4)
    bounded = fit_baselines(train, limits={"yaw": (-1.0, 1.0)})
    predictions = bounded.predictions(train[0])
    assert predictions["ridge"][:, 1].min() >= -1.0 and predictions["ridge"][:, 1].max() <= 1.0
    assert bounded.describe()["ridge"]["pixels"] == [16, 8]


def test_one_clip_is_cross_validated_in_blocks():
    fitted = fit_baselines(pixel_clips(1, frames=60))
    assert fitted.penalty in RIDGE_PENALTIES
