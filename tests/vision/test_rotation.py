"""The visual rotation estimate: known rotations, the simulator's odometry, degenerate input."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from imitgp.data import Camera, Dataset
from imitgp.evaluate.context import rotations
from imitgp.vision.flow import derotate
from imitgp.vision.rotation import clip_yaw, estimate_yaw

DATASETS = Path(__file__).resolve().parents[2] / "datasets"


def _texture(width: int = 320, height: int = 160, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return cv2.GaussianBlur(rng.uniform(0, 255, (height, width)).astype(np.float32), (0, 0), 2.0)


@pytest.mark.parametrize("degrees", [-6.0, -2.5, -0.7, 0.0, 0.4, 1.5, 5.0])
def test_a_pure_rotation_is_measured(degrees):
    camera = Camera.from_hfov(320, 160, 100.0)
    previous = _texture()
    # what the camera sees after turning by ``degrees`` (left positive), as de-rotation models it
    current = derotate(previous, k=camera.k, yaw_rad=math.radians(degrees))
    estimate = math.degrees(estimate_yaw(previous, current, k=camera.k))
    # phase correlation is sub-pixel to ~0.3 px: 0.2 degrees at 160 px for a 100 degree lens
    assert estimate == pytest.approx(degrees, abs=0.25)


def test_turning_left_moves_the_scene_right_and_reads_positive():
    camera = Camera.from_hfov(160, 80, 90.0)
    previous = _texture(160, 80, seed=3)
    shifted = np.roll(previous, 2, axis=1)  # content moves right
    assert estimate_yaw(previous, shifted, k=camera.k) > 0
    assert estimate_yaw(shifted, previous, k=camera.k) < 0


def test_static_tiny_and_flat_images_give_no_rotation():
    camera = Camera.from_hfov(64, 32, 90.0)
    image = _texture(64, 32)
    assert estimate_yaw(image, image, k=camera.k) == pytest.approx(0.0, abs=1e-6)
    tiny = Camera.from_hfov(3, 3, 90.0)
    assert estimate_yaw(np.zeros((3, 3)), np.ones((3, 3)), k=tiny.k) == 0.0
    flat = np.full((32, 64), 100.0, np.float32)
    assert estimate_yaw(flat, flat, k=camera.k) == 0.0
    with pytest.raises(ValueError, match="differ in size"):
        estimate_yaw(np.zeros((32, 64)), np.zeros((32, 60)), k=camera.k)


def test_on_the_simulator_the_estimate_follows_odometry():
    # the simulator's odometry is the true rotation: the documented accuracy (docs/learning.md)
    errors, truths = [], []
    with Dataset.open(DATASETS / "corridor-sim.mcap") as ds:
        for info in ds.clips[:8]:
            clip = ds.clip(info, size=(160, 80))
            truth = rotations(clip, "odometry")
            estimate = clip_yaw(clip.frames, clip.camera.k)
            assert estimate[0] == 0.0
            errors.append(estimate[1:] - truth[1:])
            truths.append(truth[1:])
    error, truth = np.degrees(np.concatenate(errors)), np.degrees(np.concatenate(truths))
    rms_error, rms_truth = np.sqrt(np.mean(error**2)), np.sqrt(np.mean(truth**2))
    assert rms_error < 0.3 and rms_error < 0.2 * rms_truth, (rms_error, rms_truth)
    assert np.corrcoef(error + truth, truth)[0, 1] > 0.98
