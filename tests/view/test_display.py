"""How node outputs become pictures: display ranges, flow colours and arrows, JPEG, tree layout."""

from __future__ import annotations

import cv2
import numpy as np

from imitgp.view import _display as d


def test_unsigned_images_stretch_between_percentiles():
    frames = [np.linspace(10, 200, 64 * 32, dtype=np.float32).reshape(32, 64) for _ in range(3)]
    shown = d.display_range(frames)
    assert not shown.signed and 10 <= shown.lo < 12 and 198 < shown.hi <= 200
    u8 = d.to_uint8(frames, shown)
    assert u8.dtype == np.uint8 and u8.shape == (3, 32, 64)
    assert u8.min() == 0 and u8.max() == 255


def test_signed_images_are_symmetric_about_zero_and_bad_pixels_black():
    frame = np.linspace(-3, 5, 100, dtype=np.float32).reshape(10, 10)
    frame[0, 0] = np.nan
    shown = d.display_range([frame])
    assert shown.signed and shown.lo == -shown.hi and "mid-gray" in shown.describe()
    u8 = d.to_uint8([np.zeros((10, 10), np.float32), frame], shown)
    assert (u8[0] == 128).all()  # 0 is mid-gray
    assert u8[1, 0, 0] == 0


def test_flat_images_get_a_range():
    shown = d.display_range([np.full((4, 4), 7.0, np.float32)])
    assert shown.hi - shown.lo == 1.0
    assert (d.to_uint8([np.full((4, 4), 7.0, np.float32)], shown) == 128).all()


def test_flow_hue_is_direction_and_value_magnitude():
    flows = []
    for u, v in ((2.0, 0.0), (-2.0, 0.0), (0.0, 2.0), (1.0, 0.0)):  # right, left, down (y down), half
        flow = np.zeros((8, 8, 2), np.float32)
        flow[..., 0], flow[..., 1] = u, v
        flows.append(flow)
    rgb = d.flow_to_rgb(flows, scale=2.0)
    right, left, _, half = (rgb[i, 4, 4].astype(int) for i in range(4))
    assert right.argmax() == 0 and right[0] == 255  # red
    assert left[0] < 10 and left[1] > 240 and left[2] > 240  # cyan
    hue = cv2.cvtColor(rgb[2:3, 4:5, 4], cv2.COLOR_RGB2HSV)[0, 0, 0] * 2  # degrees
    assert abs(int(hue) - 90) <= 4
    assert abs(int(half.max()) - 128) <= 2


def test_flow_arrows_are_cell_means_scaled_to_a_cell():
    flow = np.zeros((32, 64, 2), np.float32)
    flow[..., 0] = 3.0
    origins, vectors, gain = d.flow_arrows([flow, -flow], scale=3.0)
    assert origins.shape[1] == 2 and vectors.shape == (2, len(origins), 2)
    assert (origins[:, 0] > 0).all() and (origins[:, 0] < 64).all() and (origins[:, 1] < 32).all()
    np.testing.assert_allclose(vectors[0, :, 0], 3.0 * gain)
    np.testing.assert_allclose(vectors[1, :, 0], -3.0 * gain)
    assert gain * 3.0 == 4.0  # a 64-pixel-wide image has 16 cells of 4 px


def test_jpeg_only_where_it_helps():
    rng = np.random.default_rng(0)
    noise = rng.integers(0, 256, (3, 32, 64), dtype=np.uint8)
    smooth = np.stack([cv2.GaussianBlur(f, (0, 0), 3) for f in noise])
    assert not d.jpeg_helps(d.encode_jpeg(noise, 85), noise)
    blobs = d.encode_jpeg(smooth, 85)
    assert d.jpeg_helps(blobs, smooth)
    back = cv2.imdecode(np.frombuffer(blobs[0], np.uint8), cv2.IMREAD_GRAYSCALE)
    assert np.abs(back.astype(int) - smooth[0]).mean() < 4


def test_tree_layout_puts_parents_above_the_middle_of_their_children():
    edges = [("r", "a"), ("r", "b"), ("b", "c"), ("b", "d")]
    pos = d.tree_layout(edges, ["r", "s"])
    assert pos["r"][1] < pos["a"][1] < pos["c"][1]
    assert pos["b"][0] == (pos["c"][0] + pos["d"][0]) / 2
    assert pos["s"][0] > max(x for x, _ in pos.values() if x != pos["s"][0])
