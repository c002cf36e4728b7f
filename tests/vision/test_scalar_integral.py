"""Window integrals (formula 1) against a direct mean; scalar operators and terminals."""

from __future__ import annotations

import numpy as np
import pytest

from imitgp.kinds import Window, WindowPairs
from imitgp.vision.integral import window_bounds
from imitgp.registry import get


def test_window_integral_matches_a_direct_mean_of_the_pixels():
    rng = np.random.default_rng(1)
    image = rng.uniform(0, 255, (37, 53)).astype(np.float32)
    windows = WindowPairs(mean_extra=3.0).sample(rng)
    ours = get("windowsIntegralCompute").fn(image, alpha0=12.5, windows=windows)
    expected = 12.5
    for w in windows:
        (x0, x1, y0, y1), (rx0, rx1, ry0, ry1) = window_bounds(w, 53, 37)
        mu_left = image[y0:y1, x0:x1].astype(np.float64).mean()
        mu_right = image[ry0:ry1, rx0:rx1].astype(np.float64).mean()
        expected += w.alpha * (mu_left + mu_right if w.sign == "+" else mu_left - mu_right)
    assert ours == pytest.approx(expected, rel=1e-9)


def test_window_pairs_mirror_about_the_vertical_axis():
    left, right = window_bounds(Window(0.1, 0.25, 0.0, 0.5, "+", 1.0), 100, 10)
    assert left == (10, 25, 0, 5) and right == (75, 90, 0, 5)
    # a balanced image (left = right mirrored) gives 0 for a '-' pair
    image = np.tile(np.r_[np.arange(50), np.arange(50)[::-1]].astype(np.float32), (10, 1))
    value = get("windowsIntegralCompute").fn(image, alpha0=0.0, windows=(Window(0.1, 0.3, 0, 1, "-", 2.0),))
    assert value == pytest.approx(0.0, abs=1e-9)


def test_symmetric_window_integral_sums_every_pair_and_ignores_a_mirror():
    spec = get("symmetricWindowsIntegral").params["windows"]
    rng = np.random.default_rng(3)
    drawn = [spec.sample(rng) for _ in range(200)]
    assert {w.sign for pairs in drawn for w in pairs} == {"+"}
    assert {w.sign for pairs in drawn for w in spec.perturb(pairs, rng, 1.0)} == {"+"}
    assert spec.check((Window(0.1, 0.2, 0.0, 1.0, "-", 1.0),)) == "pair 0: sign = '-' is not one of ['+']"
    assert WindowPairs().check((Window(0.1, 0.2, 0.0, 1.0, "-", 1.0),)) is None
    # an obstacle straight ahead (a dark block in the middle): a '-' pair sees nothing, a '+' pair sees it
    image = np.full((40, 80), 200.0, np.float32)
    image[10:30, 30:50] = 20.0
    pair = Window(0.35, 0.5, 0.0, 1.0, "+", 1.0)
    ahead = get("symmetricWindowsIntegral").fn(image, alpha0=0.0, windows=(pair,))
    free = get("symmetricWindowsIntegral").fn(np.full_like(image, 200.0), alpha0=0.0, windows=(pair,))
    assert ahead < free - 100.0
    difference = get("windowsIntegralCompute").fn(image, alpha0=0.0, windows=(Window(0.35, 0.5, 0.0, 1.0, "-", 1.0),))
    assert difference == pytest.approx(0.0, abs=1e-9)
    assert get("symmetricWindowsIntegral").fn(image[:, ::-1].copy(), alpha0=0.0, windows=drawn[0]) == \
        pytest.approx(get("symmetricWindowsIntegral").fn(image, alpha0=0.0, windows=drawn[0]), rel=1e-12)


def test_windows_cover_at_least_one_pixel_of_a_tiny_image():
    left, right = window_bounds(Window(0.2, 0.2, 0.5, 0.5, "+", 1.0), 1, 1)
    assert left == (0, 1, 0, 1) and right == (0, 1, 0, 1)


def test_scalar_operators_work_on_series():
    a, b = np.array([1.0, 4.0, -2.0]), np.array([2.0, 0.0, 1e-9])
    np.testing.assert_allclose(get("add").fn(a, b), a + b)
    np.testing.assert_allclose(get("subtract").fn(a, b), a - b)
    np.testing.assert_allclose(get("multiply").fn(a, b), a * b)
    np.testing.assert_allclose(get("divide").fn(a, b), [0.5, 1.0, 1.0])  # protected
    np.testing.assert_allclose(get("ifThenElse").fn(a, b, a * 10, b * 10), [20.0, 40.0, 1e-8])
    np.testing.assert_array_equal(get("scalarThreshold").fn(a, level=0.5), [True, True, False])
    np.testing.assert_array_equal(get("not").fn(np.array([True, False])), [False, True])
    np.testing.assert_allclose(get("directMove").fn(a, b), np.stack([a, b], axis=1))


def test_temporal_regularize_is_a_running_mean_of_n_values():
    spec = get("temporalRegularize")
    state, values = None, []
    for x in [1.0, 2.0, 3.0, 4.0]:
        state, value = spec.fn(state, x, n=3)
        values.append(float(value))
    assert values == pytest.approx([1.0, 1.5, 2.0, 3.0])


def test_parameters_follow_table_1():
    rng = np.random.default_rng(0)
    sigmas = [get("gaussian").params["sigma"].sample(rng) for _ in range(2000)]
    assert 1e-4 <= min(sigmas) and max(sigmas) <= 20.0
    assert np.mean(sigmas) == pytest.approx(3.0, abs=0.3)
    windows = [get("lucasKanade").params["window"].sample(rng) for _ in range(500)]
    assert set(windows) == set(range(1, 16))
    n = [get("temporalRegularize").params["n"].sample(rng) for _ in range(500)]
    assert min(n) >= 1 and all(isinstance(v, int) for v in n)
    assert get("gaussian").check_params({"sigma": 25.0}) == "parameter sigma = 25.0 is outside [0.0001, 20]"
