"""Optical flow, de-rotation and projections (imitgp.vision.flow) against ground truth.

Synthetic frames: smooth random texture (Gaussian-filtered noise) translated exactly
by a Fourier phase shift (periodic, so every pixel has a true motion), zoomed about
the centre (known divergence), or seen after a pure camera rotation built here from
the ray geometry (independently of ``K R K^-1``). Bounds are on the mean endpoint
error (EPE) in the interior; docs/flow.md reports the same figures.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from imitgp.vision import flow as F

H, W = 160, 320
MARGIN = 16  # interior: pixels this far from the border


def texture_pair(
    shift: tuple[float, float],
    *,
    sigma: float = 1.5,
    seed: int = 0,
    shape: tuple[int, int] = (H, W),
) -> tuple[np.ndarray, np.ndarray]:
    """(prev, cur) with cur(x + dx, y + dy) = prev(x, y) exactly (periodic texture)."""
    height, width = shape
    rng = np.random.default_rng(seed)
    fy = np.fft.fftfreq(height)[:, None]
    fx = np.fft.fftfreq(width)[None, :]
    spectrum = np.fft.fft2(rng.standard_normal(shape)) * np.exp(
        -2 * (np.pi * sigma) ** 2 * (fx**2 + fy**2)
    )
    dx, dy = shift
    prev = np.real(np.fft.ifft2(spectrum))
    cur = np.real(np.fft.ifft2(spectrum * np.exp(-2j * np.pi * (fx * dx + fy * dy))))
    scale, mean = 40.0 / prev.std(), prev.mean()
    return ((prev - mean) * scale + 128).astype(np.float32), ((cur - mean) * scale + 128).astype(
        np.float32
    )


def smooth_texture(
    shape: tuple[int, int] = (H, W), *, sigma: float = 2.0, seed: int = 3
) -> np.ndarray:
    rng = np.random.default_rng(seed)
    image = cv2.GaussianBlur(rng.standard_normal(shape).astype(np.float32), (0, 0), sigma)
    return ((image - image.mean()) / image.std() * 40 + 128).astype(np.float32)


def interior(array: np.ndarray, margin: int = MARGIN) -> np.ndarray:
    return array[margin:-margin, margin:-margin]


def mean_epe(
    flow: np.ndarray, truth: np.ndarray | tuple[float, float], margin: int = MARGIN
) -> float:
    error = interior(flow, margin) - (
        np.asarray(truth) if isinstance(truth, tuple) else interior(truth, margin)
    )
    return float(np.hypot(error[..., 0], error[..., 1]).mean())


METHODS = {
    "horn_schunck": lambda p, c: F.horn_schunck(p, c, alpha2=2.0),
    "lucas_kanade_7": lambda p, c: F.lucas_kanade(p, c, window=7),
    "lucas_kanade_15": lambda p, c: F.lucas_kanade(p, c, window=15),
    "block_matching": lambda p, c: F.block_matching(p, c),
}

# Mean EPE bounds, pixels (measured about half of each; see docs/flow.md).
EPE_BOUND = {
    ((1.3, -0.7), "horn_schunck"): 0.4,
    ((1.3, -0.7), "lucas_kanade_7"): 0.1,
    ((1.3, -0.7), "lucas_kanade_15"): 0.1,
    ((1.3, -0.7), "block_matching"): 0.5,
    ((5.0, 2.0), "horn_schunck"): 0.5,
    ((5.0, 2.0), "lucas_kanade_7"): 0.15,
    ((5.0, 2.0), "lucas_kanade_15"): 0.2,
    ((5.0, 2.0), "block_matching"): 0.3,
}


@pytest.mark.parametrize("shift", [(1.3, -0.7), (5.0, 2.0)])
@pytest.mark.parametrize("method", sorted(METHODS))
def test_translation_endpoint_error(shift, method):
    prev, cur = texture_pair(shift, seed=1)
    flow = METHODS[method](prev, cur)
    assert flow.shape == (H, W, 2) and flow.dtype == np.float32
    assert mean_epe(flow, shift) < EPE_BOUND[shift, method]


def test_flow_sign_convention_cur_at_x_plus_u_is_prev():
    prev, cur = texture_pair((3.0, -2.0), seed=2)
    for method in METHODS.values():
        u, v = interior(method(prev, cur)).reshape(-1, 2).mean(axis=0)
        assert u == pytest.approx(3.0, abs=0.3) and v == pytest.approx(-2.0, abs=0.3)


def test_zoom_time_to_contact():
    """Zoom about the centre by s: flow (s-1)(x-c), div 2(s-1), TTC 1/(s-1) = 20 frames."""
    s = 1.05
    prev = smooth_texture()
    cx, cy = (W - 1) / 2, (H - 1) / 2
    zoom = np.array([[s, 0.0, (1 - s) * cx], [0.0, s, (1 - s) * cy]])
    cur = cv2.warpAffine(prev, zoom, (W, H), flags=cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT)
    ys, xs = np.mgrid[0:H, 0:W].astype(np.float32)
    truth = np.dstack(((s - 1) * (xs - cx), (s - 1) * (ys - cy)))
    # median TTC (frames) within these relative tolerances; mean divergence within 5 %
    tolerance = {
        "horn_schunck": 0.15,
        "lucas_kanade_7": 0.1,
        "lucas_kanade_15": 0.1,
        "block_matching": 0.1,
    }
    for name, method in METHODS.items():
        flow = method(prev, cur)
        ttc = interior(F.time_to_contact(flow), 24)
        assert np.median(ttc) == pytest.approx(1 / (s - 1), rel=tolerance[name]), name
        assert interior(F.divergence(flow), 24).mean() == pytest.approx(2 * (s - 1), rel=0.05), name
        assert mean_epe(flow, truth, 24) < 0.25, name


def test_time_to_contact_is_protected_and_bounded():
    zero = np.zeros((8, 9, 2), np.float32)
    assert np.all(F.time_to_contact(zero) == F.TTC_LIMIT)
    ys, xs = np.mgrid[0:32, 0:32].astype(np.float32)
    receding = np.dstack((-0.1 * xs, -0.1 * ys))  # div = -0.2: TTC = -10 frames
    assert interior(F.time_to_contact(receding), 4) == pytest.approx(-10.0, rel=1e-4)
    tiny = np.dstack((1e-6 * xs, 1e-6 * ys))
    ttc = F.time_to_contact(tiny)
    assert np.all(np.isfinite(ttc)) and np.all(np.abs(ttc) <= F.TTC_LIMIT)


def test_projections():
    rng = np.random.default_rng(5)
    flow = rng.normal(0, 3, (7, 11, 2)).astype(np.float32)
    before = flow.copy()
    u, v = flow[..., 0], flow[..., 1]
    np.testing.assert_array_equal(F.horizontal(flow), u)
    np.testing.assert_array_equal(F.vertical(flow), v)
    np.testing.assert_allclose(F.euclidean_norm(flow), np.hypot(u, v), rtol=1e-5)
    np.testing.assert_allclose(F.manhattan_norm(flow), np.abs(u) + np.abs(v), rtol=1e-6)
    for project in (
        F.horizontal,
        F.vertical,
        F.euclidean_norm,
        F.manhattan_norm,
        F.time_to_contact,
    ):
        out = project(flow)
        assert out.shape == (7, 11) and out.dtype == np.float32 and out.flags.c_contiguous
    np.testing.assert_array_equal(flow, before)
    horizontal = F.horizontal(flow)
    horizontal[:] = 0
    np.testing.assert_array_equal(flow, before)  # a projection never aliases its input


# --- de-rotation ---------------------------------------------------------------------


def camera_k(width: int = W, height: int = H, hfov_deg: float = 100.0) -> np.ndarray:
    f = (width / 2) / math.tan(math.radians(hfov_deg) / 2)
    return np.array([[f, 0.0, (width - 1) / 2], [0.0, f, (height - 1) / 2], [0.0, 0.0, 1.0]])


def rotated_view(prev: np.ndarray, k: np.ndarray, yaw: float) -> np.ndarray:
    """The frame after the robot turned by ``yaw`` (left positive), from ray geometry.

    World axes as the previous camera: x right, y down, z forward. After turning left
    by yaw the camera looks along (-sin, 0, cos), its right axis is (cos, 0, sin).
    Each current pixel's ray is expressed in the previous camera and projected.
    """
    f, cx, cy = k[0, 0], k[0, 2], k[1, 2]
    ys, xs = np.mgrid[0 : prev.shape[0], 0 : prev.shape[1]].astype(np.float64)
    xn, yn = (xs - cx) / f, (ys - cy) / f
    right = (math.cos(yaw), 0.0, math.sin(yaw))
    forward = (-math.sin(yaw), 0.0, math.cos(yaw))
    ray_x = xn * right[0] + forward[0]
    ray_z = xn * right[2] + forward[2]
    map_x = (cx + f * ray_x / ray_z).astype(np.float32)
    map_y = (cy + f * yn / ray_z).astype(np.float32)
    return cv2.remap(prev, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def test_turning_left_moves_content_right():
    k = camera_k()
    prev = smooth_texture()
    yaw = math.radians(3.0)
    cur = rotated_view(prev, k, yaw)
    expected = k[0, 0] * math.tan(yaw)  # ~7 px at the centre
    u, v = (
        F.lucas_kanade(prev, cur, window=15)[H // 2 - 8 : H // 2 + 8, W // 2 - 8 : W // 2 + 8]
        .reshape(-1, 2)
        .mean(0)
    )
    assert u == pytest.approx(expected, rel=0.05) and abs(v) < 0.2
    derotated = F.derotate(prev, k=k, yaw_rad=yaw)
    assert np.abs(interior(derotated, 24) - interior(cur, 24)).max() < 0.05  # gray levels
    assert np.abs(interior(prev, 24) - interior(cur, 24)).mean() > 20.0
    # and the homography itself moves the image centre right by f tan(yaw)
    point = F._yaw_homography(k, yaw) @ np.array([k[0, 2], k[1, 2], 1.0])
    assert point[0] / point[2] - k[0, 2] == pytest.approx(expected, rel=1e-9)


@pytest.mark.parametrize("method", sorted(METHODS))
def test_derotation_removes_pure_rotation_flow(method):
    k = camera_k()
    prev = smooth_texture()
    yaw = math.radians(3.0)
    cur = rotated_view(prev, k, yaw)
    raw = interior(METHODS[method](prev, cur), 24)
    flow = interior(METHODS[method](F.derotate(prev, k=k, yaw_rad=yaw), cur), 24)
    assert np.hypot(raw[..., 0], raw[..., 1]).mean() > 6.0
    assert np.hypot(flow[..., 0], flow[..., 1]).mean() < 0.3


def test_derotate_zero_yaw_is_a_copy_and_checks_arguments():
    prev = smooth_texture((20, 30))
    out = F.derotate(prev, k=camera_k(30, 20), yaw_rad=0.0)
    np.testing.assert_array_equal(out, prev)
    assert out is not prev
    with pytest.raises(ValueError, match="k must be"):
        F.derotate(prev, k=np.eye(2), yaw_rad=0.1)
    with pytest.raises(ValueError, match="yaw_rad"):
        F.derotate(prev, k=camera_k(30, 20), yaw_rad=float("nan"))


# --- independent implementations -----------------------------------------------------


def test_horn_schunck_matches_pyoptflow_at_one_level():
    """pyoptflow squares its alpha; same 2x2x2 derivatives and 1/6-1/12 average as ours.

    It pads with zeros where we replicate, and the difference travels one pixel per
    iteration, so beyond ``iterations + 2`` pixels from the border the two agree to
    float32 rounding (theirs runs in float64): max |difference| < 1e-3 px.
    """
    pyoptflow = pytest.importorskip(
        "pyoptflow", reason="pyoptflow (test extra) is the reference Horn-Schunck"
    )
    prev, cur = texture_pair((0.4, -0.3), seed=4, shape=(64, 96))
    alpha2, iterations = 4.0, 20
    u_ref, v_ref = pyoptflow.HornSchunck(prev, cur, alpha=math.sqrt(alpha2), Niter=iterations)
    flow = F.horn_schunck(prev, cur, alpha2=alpha2, iterations=iterations, levels=1)
    margin = iterations + 2
    assert np.abs(interior(flow[..., 0], margin) - interior(u_ref, margin)).max() < 1e-3
    assert np.abs(interior(flow[..., 1], margin) - interior(v_ref, margin)).max() < 1e-3


def test_lucas_kanade_matches_skimage_ilk():
    """skimage's iLK returns (v, u) (row, column) with our convention
    (moving(r + v, c + u) = reference(r, c)); radius r is our window 2r + 1. It uses
    its own pyramid (down to 16 px) and 10 warps per level, central differences of the
    warped image and mirror borders: mean |difference| < 0.02 px in the interior.
    """
    registration = pytest.importorskip(
        "skimage.registration", reason="scikit-image (test extra) is the reference LK"
    )
    prev, cur = texture_pair((1.3, -0.7), seed=6)
    reference = registration.optical_flow_ilk(prev, cur, radius=3)
    flow = F.lucas_kanade(prev, cur, window=7)
    assert np.abs(interior(flow[..., 0]) - interior(reference[1])).mean() < 0.02
    assert np.abs(interior(flow[..., 1]) - interior(reference[0])).mean() < 0.02


# --- degenerate input, purity --------------------------------------------------------

ALL = {
    **METHODS,
    "horn_schunck_alpha0": lambda p, c: F.horn_schunck(p, c, alpha2=0.0),
    "horn_schunck_alpha100": lambda p, c: F.horn_schunck(p, c, alpha2=100.0),
    "lucas_kanade_1": lambda p, c: F.lucas_kanade(p, c, window=1),
    "lucas_kanade_2": lambda p, c: F.lucas_kanade(p, c, window=2),
}

SHAPES = [(1, 1), (2, 3), (3, 2), (1, 40), (5, 7), (9, 17), (16, 16), (31, 33)]


@pytest.mark.parametrize("shape", SHAPES)
def test_degenerate_inputs_give_finite_flow(shape):
    rng = np.random.default_rng(7)
    cases = [
        (np.zeros(shape, np.float32), np.zeros(shape, np.float32)),
        (np.full(shape, 200.0, np.float32), np.full(shape, 200.0, np.float32)),
        (np.full(shape, 10.0, np.float32), np.full(shape, 250.0, np.float32)),
        (
            rng.uniform(0, 255, shape).astype(np.float32),
            rng.uniform(0, 255, shape).astype(np.float32),
        ),
        (
            rng.uniform(-1e30, 1e30, shape).astype(np.float32),
            rng.uniform(-1e30, 1e30, shape).astype(np.float32),
        ),
        (rng.uniform(-1e-30, 1e-30, shape).astype(np.float32), np.zeros(shape, np.float32)),
    ]
    for prev, cur in cases:
        for name, method in ALL.items():
            flow = method(prev, cur)
            assert flow.shape == (*shape, 2) and flow.dtype == np.float32, name
            assert np.all(np.isfinite(flow)), (name, shape)
            for project in (
                F.horizontal,
                F.vertical,
                F.euclidean_norm,
                F.manhattan_norm,
                F.time_to_contact,
            ):
                image = project(flow)
                assert image.shape == shape and np.all(np.isfinite(image)), (name, project.__name__)
        assert np.all(np.isfinite(F.derotate(prev, k=camera_k(shape[1], shape[0]), yaw_rad=0.05)))


def test_constant_images_give_zero_flow():
    prev = np.full((24, 40), 90.0, np.float32)
    for name, method in ALL.items():
        assert np.all(method(prev, prev) == 0.0), name


def test_pure_deterministic_and_float32():
    prev, cur = texture_pair((0.7, 0.4), seed=8, shape=(48, 64))
    prev64, saved_prev, saved_cur = prev.astype(np.float64), prev.copy(), cur.copy()
    for name, method in ALL.items():
        first, second = method(prev, cur), method(prev, cur)
        np.testing.assert_array_equal(first, second, err_msg=name)
        np.testing.assert_array_equal(prev, saved_prev)
        np.testing.assert_array_equal(cur, saved_cur)
        assert method(prev64, cur).dtype == np.float32, name
    derotated = F.derotate(prev, k=camera_k(64, 48), yaw_rad=0.02)
    assert derotated.dtype == np.float32
    np.testing.assert_array_equal(prev, saved_prev)


def test_pyramid_stops_before_tiny_levels():
    from imitgp.vision._flow_pyramid import MIN_LEVEL_SIZE, level_count

    assert level_count((160, 320), F.PYRAMID_LEVELS) == F.PYRAMID_LEVELS
    assert level_count((1, 1), 4) == 1
    assert level_count((2 * MIN_LEVEL_SIZE - 2, 100), 4) == 1  # a half level would have 7 rows
    assert level_count((2 * MIN_LEVEL_SIZE - 1, 100), 4) == 2  # pyrDown rounds up: 8 rows
    assert level_count((4 * MIN_LEVEL_SIZE, 100), 4) == 3


def test_bad_arguments_raise_value_error():
    image = np.zeros((8, 8), np.float32)
    with pytest.raises(ValueError, match="same shape"):
        F.horn_schunck(image, np.zeros((8, 9), np.float32), alpha2=1.0)
    with pytest.raises(ValueError, match="2-D image"):
        F.lucas_kanade(np.zeros((8, 8, 3), np.float32), np.zeros((8, 8, 3), np.float32), window=3)
    with pytest.raises(ValueError, match="alpha2"):
        F.horn_schunck(image, image, alpha2=-1.0)
    for window in (0, 16, 2.5):
        with pytest.raises(ValueError, match="window"):
            F.lucas_kanade(image, image, window=window)
    with pytest.raises(ValueError, match="levels"):
        F.horn_schunck(image, image, alpha2=1.0, levels=0)
    with pytest.raises(ValueError, match="flow must have shape"):
        F.time_to_contact(np.zeros((4, 4), np.float32))


def misaligned(array: np.ndarray, offset: int) -> np.ndarray:
    """A C-contiguous copy of ``array`` starting ``offset`` elements into a buffer."""
    buffer = np.empty(array.size + 16, array.dtype)
    view = buffer[offset : offset + array.size].reshape(array.shape)
    view[...] = array
    return view


def test_results_do_not_depend_on_memory_alignment():
    """SIMD code paths chosen by alignment must not change a bit (batched == streaming)."""
    prev, cur = texture_pair((0.6, -0.4), seed=9, shape=(37, 53))
    flow = F.lucas_kanade(prev, cur, window=5)
    k = camera_k(53, 37)
    for name, method in {**ALL, "derotate": lambda p, c: F.derotate(p, k=k, yaw_rad=0.05)}.items():
        reference = method(prev, cur)
        for offset in (1, 3, 6):
            result = method(misaligned(prev, offset), misaligned(cur, offset + 1))
            np.testing.assert_array_equal(result, reference, err_msg=name)
    projections = (F.horizontal, F.vertical, F.euclidean_norm, F.manhattan_norm, F.time_to_contact)
    for project in projections:
        reference = project(flow)
        for offset in (1, 3, 6):
            np.testing.assert_array_equal(project(misaligned(flow, offset)), reference)
