import math

import numpy as np
import pytest

from imitgp.data.camera import Camera
from imitgp.data.units import cmps_to_mps, degps_to_radps, mps_to_cmps, radps_to_degps


def test_speed_conversions_are_exact_inverses():
    assert mps_to_cmps(0.3) == pytest.approx(30.0)
    assert cmps_to_mps(mps_to_cmps(np.array([0.1, -0.25]))) == pytest.approx([0.1, -0.25])


def test_yaw_conversion_keeps_left_positive():
    assert radps_to_degps(math.pi) == pytest.approx(180.0)
    assert radps_to_degps(-0.5) < 0
    assert degps_to_radps(radps_to_degps(0.7)) == pytest.approx(0.7)


def test_camera_from_hfov_round_trips_its_field_of_view():
    cam = Camera.from_hfov(320, 160, 100.0)
    assert cam.hfov_deg == pytest.approx(100.0)
    # square pixels: the vertical field follows from the aspect ratio
    assert cam.vfov_deg == pytest.approx(math.degrees(2 * math.atan(80 / cam.fx)))
    assert Camera.from_k(320, 160, cam.k.ravel()) == cam


def test_resized_camera_keeps_the_lens():
    cam = Camera.from_hfov(640, 480, 60.0)
    small = cam.resized(320, 160)
    assert small.hfov_deg == pytest.approx(60.0)
    assert small.vfov_deg == pytest.approx(cam.vfov_deg)
    assert small.cx == pytest.approx(159.5) and small.cy == pytest.approx(79.5)


@pytest.mark.parametrize("hfov", [0.0, 180.0, -5.0])
def test_camera_refuses_impossible_fields_of_view(hfov):
    with pytest.raises(ValueError, match="field of view"):
        Camera.from_hfov(320, 160, hfov)
