"""Kinematics and collisions: the robot never passes a wall; it slides or stops."""

from __future__ import annotations

import math

import numpy as np

from imitgp.sim.env import SimWorld
from imitgp.sim.protocol import Command
from imitgp.sim.robot import integrate, wrap_angle


def test_integrate_straight_and_arc():
    assert integrate(0.0, 0.0, 0.0, 1.0, 0.0, 2.0) == (2.0, 0.0, 0.0)
    x, y, yaw = integrate(0.0, 0.0, 0.0, 1.0, 1.0, math.pi)        # half a unit circle
    assert math.isclose(x, 0.0, abs_tol=1e-12) and math.isclose(y, 2.0) and math.isclose(yaw, math.pi)


def test_wrap_angle():
    assert math.isclose(wrap_angle(3 * math.pi), math.pi)
    assert math.isclose(wrap_angle(-math.pi / 2 - 2 * math.pi), -math.pi / 2)


def test_robot_driven_into_walls_never_passes_them():
    sim = SimWorld("bookshelves", camera=False)
    rng = np.random.default_rng(3)
    r = sim.world.robot.radius
    segs = sim.collider.segments
    for _ in range(12):
        obs = sim.reset("a", start=(rng.uniform(0.5, 1.0), rng.uniform(0.5, 5.5), rng.uniform(-math.pi, math.pi)))
        for _ in range(40):
            obs = sim.step(Command(rng.uniform(0.5, 1.2), rng.uniform(-0.5, 0.5)), 0.1)
            p = obs.pose
            assert r - 1e-6 <= p.x <= 6.0 - r + 1e-6 and r - 1e-6 <= p.y <= 6.0 - r + 1e-6
            d = np.min(np.hypot(*_nearest(segs, p.x, p.y)))
            assert d >= r - 1e-6


def _nearest(segs, x, y):
    a, b = segs[:, :2], segs[:, 2:]
    e = b - a
    t = np.clip(((np.array([x, y]) - a) * e).sum(1) / (e * e).sum(1), 0, 1)
    p = a + t[:, None] * e
    return (p[:, 0] - x, p[:, 1] - y)


def test_robot_slides_along_a_wall_and_reports_contact():
    sim = SimWorld("bookshelves", camera=False)
    sim.reset("a", start=(1.0, 0.5, math.radians(-150)))            # into the wall y = 0
    for _ in range(20):
        obs = sim.step(Command(0.5, 0.0), 0.1)
    assert obs.blocked
    assert math.isclose(obs.pose.y, sim.world.robot.radius, abs_tol=1e-3)
    assert obs.pose.x < 0.6                                         # slid west along the wall
    assert obs.obstacle_distance_m < 0.01
    assert sim.contact_time > 1.0


def test_head_on_push_stops():
    sim = SimWorld("bookshelves", camera=False)
    sim.reset("a", start=(3.0, 0.5, -math.pi / 2))
    for _ in range(10):
        obs = sim.step(Command(1.0, 0.0), 0.1)
    assert math.isclose(obs.pose.x, 3.0, abs_tol=1e-6)
    assert math.isclose(obs.pose.y, sim.world.robot.radius, abs_tol=1e-3)
