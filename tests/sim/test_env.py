"""SimWorld implements the adapter protocol: rates, units, target, determinism."""

from __future__ import annotations

import math

import numpy as np

from imitgp.sim.env import SimWorld
from imitgp.sim.protocol import Command, Simulator


def test_simworld_is_a_simulator():
    assert isinstance(SimWorld("bookshelves-1", camera=False), Simulator)


def test_camera_runs_at_10_hz_and_physics_at_50():
    sim = SimWorld("bookshelves", size=(80, 40))
    obs = sim.reset("a")
    assert obs.image.shape == (40, 80) and obs.image_t == 0.0
    obs = sim.step(Command(0.2, 0.0), 0.06)
    assert math.isclose(obs.t, 0.06) and obs.image_t == 0.0
    obs = sim.step(Command(0.2, 0.0), 0.06)
    assert math.isclose(obs.t, 0.12) and math.isclose(obs.image_t, 0.1)
    obs = sim.step(Command(0.2, 0.0), 0.01)                          # less than a physics step
    assert math.isclose(obs.t, 0.12)
    obs = sim.step(Command(0.2, 0.0), 0.01)
    assert math.isclose(obs.t, 0.14)


def test_target_in_cm_and_degrees_left_positive():
    sim = SimWorld("bookshelves", camera=False)
    obs = sim.reset("c", start=(0.7, 3.2, math.pi / 2))              # facing +y, goal at +x
    assert math.isclose(obs.target_distance_cm, 460.0)
    assert math.isclose(obs.target_direction_deg, -90.0)
    obs = sim.reset("c", start=(0.7, 3.2, -math.pi / 2))
    assert math.isclose(obs.target_direction_deg, 90.0)


def test_straight_drive_and_limits_and_nan():
    sim = SimWorld("corridor", camera=False)
    sim.reset("c07", start=(2.0, 0.0, 0.0))
    obs = sim.step(Command(0.5, 0.0), 1.0)
    assert math.isclose(obs.pose.x, 2.5) and math.isclose(obs.velocity.forward, 0.5)
    obs = sim.step((100.0, 0.0), 0.1)
    assert math.isclose(obs.pose.x, 2.5 + sim.world.robot.max_forward * 0.1)
    obs = sim.step((float("nan"), float("inf")), 0.1)
    assert math.isclose(obs.pose.x, 2.5 + sim.world.robot.max_forward * 0.1)


def test_same_commands_same_frames():
    def run():
        sim = SimWorld("textured-blocks", size=(64, 32))
        sim.reset("b")
        return [sim.step(Command(0.3, 0.4), 0.1).image for _ in range(5)]
    for a, b in zip(run(), run()):
        assert np.array_equal(a, b)
