"""Spatial and temporal primitives against references (scipy.ndimage) and definitions."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

import imitgp.vision  # noqa: F401  (registers the built-in primitives)
from imitgp.registry import get


@pytest.fixture
def image():
    rng = np.random.default_rng(3)
    return ndimage.gaussian_filter(rng.uniform(0, 255, (40, 64)), 1.5).astype(np.float32)


def call(name, *inputs, **params):
    return get(name).fn(*inputs, **params)


@pytest.mark.parametrize("sigma", [0.8, 2.0, 5.0])
def test_gaussian_matches_scipy(image, sigma):
    ours = call("gaussian", image, sigma=sigma)
    ref = ndimage.gaussian_filter(image.astype(np.float64), sigma, mode="mirror", truncate=4.0)
    # interior: OpenCV's kernel radius is round(4 sigma), scipy's int(4 sigma + 0.5)
    np.testing.assert_allclose(ours[8:-8, 8:-8], ref[8:-8, 8:-8], atol=0.05)
    np.testing.assert_allclose(ours, ref, atol=0.5)


def test_laplacian_is_the_papers_kernel(image):
    kernel = np.array([[0, 1, 0], [1, -4, 1], [0, 1, 0]], float)
    ref = ndimage.correlate(image.astype(np.float64), kernel, mode="mirror")
    np.testing.assert_allclose(call("laplacian", image), ref, atol=1e-3)


@pytest.mark.parametrize("orientation,kernel", [
    ("V", [[-1, 0, 1], [-2, 0, 2], [-1, 0, 1]]),
    ("H", [[-1, -2, -1], [0, 0, 0], [1, 2, 1]]),
])
def test_sobel_kernels_match_scipy(image, orientation, kernel):
    ref = ndimage.correlate(image.astype(np.float64), np.array(kernel, float), mode="mirror")
    np.testing.assert_allclose(call("sobel", image, orientation=orientation), ref, atol=1e-3)
    # V responds to vertical edges: a left-to-right ramp gives +8 per gray level of slope
    ramp = np.tile(np.arange(10, dtype=np.float32), (6, 1))
    expected = 8.0 if orientation == "V" else 0.0
    assert call("sobel", ramp, orientation=orientation)[3, 5] == pytest.approx(expected)


def test_threshold_gives_0_or_255(image):
    out = call("threshold", image, level=128.0)
    assert set(np.unique(out)) <= {0.0, 255.0}
    np.testing.assert_array_equal(out == 255.0, image > 128.0)


def test_difference_of_gaussians(image):
    expected = call("gaussian", image, sigma=1.0) - call("gaussian", image, sigma=3.0)
    np.testing.assert_allclose(call("diffOfGaussians", image, sigma1=1.0, sigma2=3.0), expected, atol=1e-4)


def test_gabor_responds_to_its_orientation():
    y, x = np.mgrid[0:64, 0:64].astype(np.float32)
    stripes = (128 + 100 * np.cos(2 * np.pi * x / 6.0)).astype(np.float32)  # vertical stripes, period 6
    along = call("gabor", stripes, orientation=0.0, wavelength=6.0, bandwidth=1.0)
    across = call("gabor", stripes, orientation=90.0, wavelength=6.0, bandwidth=1.0)
    assert np.abs(along[20:44, 20:44]).mean() > 10 * np.abs(across[20:44, 20:44]).mean()


@pytest.mark.parametrize("coefficient,size", [(0.5, (32, 20)), (0.01, (1, 1)), (1.0, (64, 40))])
def test_subsampling_size_never_under_one_pixel(image, coefficient, size):
    out = call("subsampling", image, coefficient=coefficient)
    assert (out.shape[1], out.shape[0]) == size
    assert out.mean() == pytest.approx(image.mean(), rel=0.05)


def test_dilation_and_erosion_bracket_the_image(image):
    assert (call("dilation", image, radius=2) >= image).all()
    assert (call("erosion", image, radius=2) <= image).all()


@pytest.mark.parametrize("name", ["gaussian", "laplacian", "gabor", "diffOfGaussians", "sobel",
                                  "subsampling", "threshold", "dilation", "erosion"])
def test_filters_accept_a_one_pixel_image_and_do_not_mutate(name):
    spec = get(name)
    params = spec.sample_params(np.random.default_rng(0))
    for shape in [(1, 1), (2, 3), (40, 64)]:
        image = np.full(shape, 7.0, np.float32)
        before = image.copy()
        out = spec.fn(image, **params)
        assert out.dtype == np.float32 and np.isfinite(out).all()
        np.testing.assert_array_equal(image, before)


def test_temporal_two_frame_filters():
    a = np.array([[1.0, 5.0]], np.float32)
    b = np.array([[3.0, 2.0]], np.float32)
    np.testing.assert_array_equal(call("temporalMin", a, b), [[1.0, 2.0]])
    np.testing.assert_array_equal(call("temporalMax", a, b), [[3.0, 5.0]])
    np.testing.assert_array_equal(call("temporalSum", a, b), [[4.0, 7.0]])
    np.testing.assert_array_equal(call("temporalDiff", a, b), [[2.0, -3.0]])


def test_recursive_mean_follows_its_formula():
    spec = get("recursiveMean")
    state, out = spec.fn(None, np.full((1, 1), 10.0, np.float32), alpha=0.25)
    assert out[0, 0] == 10.0  # M_0 = I_0
    state, out = spec.fn(state, np.full((1, 1), 20.0, np.float32), alpha=0.25)
    assert out[0, 0] == pytest.approx(0.25 * 20 + 0.75 * 10)
