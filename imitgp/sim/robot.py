"""Differential-drive kinematics and collision of the simulated robot (no physics engine).

The robot is a disc of ``RobotSpec.radius`` (a Pioneer 3-DX's size) moving as a
unicycle: each physics step (50 Hz) integrates the clipped command exactly along an
arc, then resolves collisions. A step that would bring the disc into a wall or box
pushes it back out along the contact normal, so the robot slides along the obstacle;
if that cannot resolve the overlap the robot stays where it was (it stops). A step
moves at most ``max_forward / 50`` = 2.4 cm, far less than the radius, so the robot
cannot tunnel through a wall. Obstacle distances come from a 1 cm distance grid, and
from the exact segment distance near contact and near the 18 cm contact threshold.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from imitgp.sim.geometry import DistanceGrid, clearance, nearest_point
from imitgp.sim.protocol import CONTACT_DISTANCE_M
from imitgp.sim.world import RobotSpec, World

__all__ = ["Collider", "RobotState", "integrate"]

_GRID_SLACK = 0.03    # m: the grid may be this far off (rasterisation), with margin


@dataclass(frozen=True)
class RobotState:
    """Pose and achieved velocity.

    Attributes
    ----------
    x, y, yaw : float
        Pose in m, m, rad (yaw wrapped to (-pi, pi]).
    forward, yaw_rate : float
        Velocity achieved in the last step, m/s and rad/s.
    """

    x: float
    y: float
    yaw: float
    forward: float = 0.0
    yaw_rate: float = 0.0


def wrap_angle(a: float) -> float:
    """Angle wrapped to (-pi, pi]."""
    a = math.fmod(a + math.pi, 2.0 * math.pi)
    if a <= 0.0:
        a += 2.0 * math.pi
    return a - math.pi


def integrate(x: float, y: float, yaw: float, v: float, w: float, dt: float) -> tuple[float, float, float]:
    """Exact unicycle motion for ``dt`` s at forward ``v`` m/s and yaw rate ``w`` rad/s."""
    if abs(w) < 1e-9:
        return x + v * dt * math.cos(yaw), y + v * dt * math.sin(yaw), yaw
    yaw1 = yaw + w * dt
    r = v / w
    return x + r * (math.sin(yaw1) - math.sin(yaw)), y - r * (math.cos(yaw1) - math.cos(yaw)), yaw1


class Collider:
    """Collision tests and obstacle distances of a disc robot in a world.

    Parameters
    ----------
    world : World
        The scene (walls and boxes are obstacles).
    robot : RobotSpec, optional
        The robot (``world.robot`` by default).
    """

    def __init__(self, world: World, robot: RobotSpec | None = None) -> None:
        walls, boxes, _, _ = world.segments()
        self.segments = np.concatenate([walls, boxes])
        self.radius = (robot or world.robot).radius
        self.grid = DistanceGrid.build(self.segments, world.bounds())

    def centre_clearance(self, x: float, y: float) -> float:
        """Distance in m from the robot's centre to the nearest obstacle.

        Exact within ``_GRID_SLACK`` of contact and of the 18 cm contact rule, where
        decisions are taken; elsewhere the 1 cm grid's value (about 1 cm off at most).
        """
        g = self.grid.lookup(x, y)
        gap = g - self.radius
        if gap > _GRID_SLACK and abs(gap - CONTACT_DISTANCE_M) > _GRID_SLACK:
            return g
        return clearance(self.segments, x, y)

    def obstacle_distance(self, x: float, y: float) -> float:
        """Distance in m from the robot's outline to the nearest obstacle (>= 0)."""
        return max(self.centre_clearance(x, y) - self.radius, 0.0)

    def move(self, x0: float, y0: float, x1: float, y1: float) -> tuple[float, float, bool]:
        """Resolve a move from (x0, y0) to (x1, y1).

        Returns
        -------
        x, y : float
            Where the robot ends, in m: the target, or the target pushed out of the
            obstacles it overlaps (sliding), or the start (stopped).
        blocked : bool
            Whether an obstacle changed the move.
        """
        if self.grid.lookup(x1, y1) > self.radius + _GRID_SLACK:
            return x1, y1, False
        x, y = x1, y1
        r = self.radius
        for _ in range(4):
            d, px, py = nearest_point(self.segments, x, y)
            if d >= r:
                break
            if d > 1e-9:
                nx, ny = (x - px) / d, (y - py) / d
            else:  # centre exactly on the obstacle: back off towards where we came from
                nx, ny = x0 - x, y0 - y
                norm = math.hypot(nx, ny) or 1.0
                nx, ny = nx / norm, ny / norm
            x, y = px + nx * (r + 1e-6), py + ny * (r + 1e-6)
        else:
            if clearance(self.segments, x, y) < r - 1e-9:
                return x0, y0, True
        blocked = (x, y) != (x1, y1)
        if blocked and math.hypot(x - x0, y - y0) > math.hypot(x1 - x0, y1 - y0) + 1e-6:
            return x0, y0, True     # never let a push move the robot further than asked
        return x, y, blocked
