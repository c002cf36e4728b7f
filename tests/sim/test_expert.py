"""The expert reaches every course's goal without contact, and centres in the corridor."""

from __future__ import annotations

import math

import numpy as np
import pytest

from imitgp.sim.env import SimWorld
from imitgp.sim.expert import Expert
from imitgp.sim.protocol import CONTACT_DISTANCE_M
from imitgp.sim.world import world_names


def _drive(sim, course_name, seed=0):
    course = sim.world.course(course_name)
    expert = Expert(sim.world, course, rng=np.random.default_rng(seed), collider=sim.collider)
    obs = sim.reset(course_name)
    expert.start(obs.pose)
    poses, least = [obs.pose], obs.obstacle_distance_m
    while not obs.goal_reached and obs.t < course.t_max:
        obs = sim.step(expert.command(obs.pose, 0.1), 0.1)
        poses.append(obs.pose)
        least = min(least, obs.obstacle_distance_m)
    return obs, poses, least


@pytest.mark.parametrize("world", world_names())
def test_expert_reaches_every_goal_without_contact(world):
    sim = SimWorld(world, camera=False)
    for name in sim.courses:
        obs, _, least = _drive(sim, name)
        assert obs.goal_reached, f"{world}/{name} stopped {obs.target_distance_cm:.0f} cm short"
        assert sim.contact_time == 0.0 and least >= CONTACT_DISTANCE_M, f"{world}/{name}: {least:.3f} m"


def test_expert_turns_away_from_the_wall_and_centres_in_the_corridor():
    sim = SimWorld("corridor", camera=False)
    _, poses, _ = _drive(sim, "c01")                        # starts at y = 0.2, 30 deg towards y > 0
    assert math.isclose(poses[0].yaw, math.radians(30))
    yaws = [p.yaw for p in poses[:15]]
    assert min(yaws) < 0.1                                   # it turned away from the left wall
    middle = [p.y for p in poses if 6.0 < p.x < 12.0]
    assert middle and max(abs(y) for y in middle) < 0.1      # centred
