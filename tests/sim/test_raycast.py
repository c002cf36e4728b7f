"""The renderer: rays hit the expected wall at the expected distance; frames are seeded."""

from __future__ import annotations

import math

import numpy as np
import pytest

from imitgp.data.camera import Camera
from imitgp.sim.geometry import ray_hits
from imitgp.sim.raycast import Renderer
from imitgp.sim.world import load_world

ROOM = """
[world]
name = "room"
seed = {seed}
wall_height = 2.5
box_height = 1.0

[[walls]]
points = [[0, 0], [6, 0], [6, 6], [0, 6]]
closed = true

[[courses]]
name = "a"
start = [2.0, 3.0]
goal = [5.0, 3.0]
"""


@pytest.fixture()
def room(tmp_path):
    def make(seed=1):
        path = tmp_path / f"room{seed}.toml"
        path.write_text(ROOM.format(seed=seed))
        return load_world(path)
    return make


def test_ray_hits_expected_wall_at_expected_distance():
    segs = np.array([[0, 0, 6, 0], [6, 0, 6, 6], [6, 6, 0, 6], [0, 6, 0, 0]], float)
    angles = np.radians([0.0, 90.0, 180.0, -90.0, 45.0])
    t, idx, u = ray_hits(segs, 2.0, 3.0, np.cos(angles), np.sin(angles))
    np.testing.assert_allclose(t[:4], [4.0, 3.0, 2.0, 3.0])
    assert list(idx[:4]) == [1, 2, 3, 0]
    np.testing.assert_allclose(u[:4], [3.0, 4.0, 3.0, 2.0])
    assert math.isclose(t[4], 3.0 * math.sqrt(2))                 # the corner (5, 6)


def test_renderer_depth_is_perpendicular_distance(room):
    r = Renderer(room())
    depth = r.depth(2.0, 3.0, 0.0)
    cam = r.camera
    assert np.allclose(depth[len(depth) // 2 - 1:len(depth) // 2 + 1], 4.0, atol=1e-9)
    # a wall facing the camera has the same perpendicular depth in every column
    # that sees it: the ray through column c hits x = 6 at depth 4 whatever c.
    slopes = (cam.cx - np.arange(cam.width)) / cam.fx
    sees_front = np.abs(3.0 + 4.0 * slopes - 3.0) < 3.0
    assert np.allclose(depth[sees_front], 4.0)


def test_wall_edges_appear_at_projected_rows(room):
    world = room()
    cam = Camera.from_hfov(320, 160, 100.0)
    image = Renderer(world, cam).render(2.0, 3.0, 0.0)
    assert image.shape == (160, 320) and image.dtype == np.uint8
    # the wall 4 m ahead spans heights 0..2.5 m; the camera is 0.3 m high
    hc, z = world.robot.camera_height, 4.0
    top = cam.cy - cam.fy * (world.wall_height - hc) / z
    bottom = cam.cy + cam.fy * hc / z
    column = image[:, 160].astype(int)
    jumps = np.flatnonzero(np.abs(np.diff(column)) > 12)
    assert np.min(np.abs(jumps - top)) <= 2
    assert np.min(np.abs(jumps - bottom)) <= 2


def test_same_seed_same_frames_other_seed_other_frames(room):
    pose = (2.0, 2.5, 0.4)
    a = Renderer(room(seed=5)).render(*pose)
    b = Renderer(room(seed=5)).render(*pose)
    c = Renderer(room(seed=6)).render(*pose)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_builtin_views_are_not_flat():
    for name in ("bookshelves", "corridor", "textured-blocks"):
        world = load_world(name)
        image = Renderer(world).render(*world.courses[0].start)
        assert image.std() > 15, name


def test_box_hides_wall_behind_it(tmp_path):
    text = ROOM.format(seed=1).replace(
        "[[courses]]", "[[boxes]]\ncenter = [4.0, 3.0]\nsize = [0.4, 2.0]\ntexture = \"plain\"\n\n[[courses]]")
    text = text.replace("goal = [5.0, 3.0]", "goal = [1.0, 1.0]")
    path = tmp_path / "boxed.toml"
    path.write_text(text)
    r = Renderer(load_world(path))
    depth = r.depth(2.0, 3.0, 0.0)
    assert math.isclose(depth[160], 1.8, abs_tol=1e-9)
