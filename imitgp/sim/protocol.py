"""The simulator adapter protocol: what closed-loop evaluation may ask of a world.

Everything that evaluates controllers in closed loop (goal reaching vs contact,
Barate & Manzanera 2009, sec. 4.1, formula 2) talks to a simulator only through
:class:`Simulator`: ``reset(course) -> Observation`` and
``step(command, dt) -> Observation``. The built-in world
(:class:`imitgp.sim.env.SimWorld`) implements it; another simulator plugs in by
implementing these two methods and the ``courses`` attribute.

Units: commands and poses are SI (m, m/s, rad, rad/s, yaw counter-clockwise =
left positive); the target is given in the paper's controller units (cm, degrees)
because the grammar's terminals read it directly.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Protocol, runtime_checkable

if TYPE_CHECKING:
    import numpy as np

__all__ = ["CONTACT_DISTANCE_M", "Command", "Observation", "Pose", "Simulator"]

CONTACT_DISTANCE_M = 0.18
"""The contact rule of sec. 4.1: time closer than this to an obstacle counts as contact."""


@dataclass(frozen=True)
class Pose:
    """A planar pose.

    Attributes
    ----------
    x, y : float
        Position in m.
    yaw : float
        Heading in rad, counter-clockwise from +x, in (-pi, pi].
    """

    x: float
    y: float
    yaw: float


@dataclass(frozen=True)
class Command:
    """A velocity command (ROS ``cmd_vel``).

    Attributes
    ----------
    forward : float
        Forward speed in m/s.
    yaw : float
        Yaw rate in rad/s, left (counter-clockwise) positive.
    """

    forward: float
    yaw: float

    @classmethod
    def from_paper_units(cls, forward_cmps: float, yaw_degps: float) -> Command:
        """Command from a controller's output in cm/s and deg/s."""
        import math

        return cls(forward_cmps / 100.0, math.radians(yaw_degps))


@dataclass(frozen=True)
class Observation:
    """What a simulator reports after ``reset`` or ``step``.

    Attributes
    ----------
    t : float
        Simulated time in s since the reset.
    image_t : float
        Simulated time in s at which ``image`` was taken (the camera runs at its own rate).
    pose : Pose
        Robot pose.
    velocity : Command
        Velocity actually achieved over the last step (after limits and collisions).
    target_distance_cm : float
        Distance from the robot to the goal in cm.
    target_direction_deg : float
        Direction of the goal relative to the heading in degrees, left positive,
        in (-180, 180].
    obstacle_distance_m : float
        Distance in m from the robot's outline to the nearest obstacle (0 in contact);
        less than ``CONTACT_DISTANCE_M`` counts as contact.
    blocked : bool
        Whether an obstacle stopped or deflected the robot during the last step.
    goal_reached : bool
        Whether the robot is within the world's goal radius of the goal.
    frame : numpy.ndarray, callable or None
        The camera frame, or a zero-argument function that renders it (a simulator
        may defer rendering until someone looks); read it through ``image``.
    """

    t: float
    image_t: float
    pose: Pose
    velocity: Command
    target_distance_cm: float
    target_direction_deg: float
    obstacle_distance_m: float
    blocked: bool
    goal_reached: bool
    frame: np.ndarray | Callable[[], np.ndarray] | None = field(default=None, repr=False, compare=False)

    @cached_property
    def image(self) -> np.ndarray | None:
        """The latest camera frame, uint8[height, width] (mono8); None if there is no camera."""
        frame = self.frame
        return frame() if callable(frame) else frame


@runtime_checkable
class Simulator(Protocol):
    """The adapter every closed-loop evaluation uses.

    Attributes
    ----------
    courses : tuple of str
        Names of the courses ``reset`` accepts.
    """

    courses: tuple[str, ...]

    def reset(self, course: str) -> Observation:
        """Put the robot at the course's start, time 0, and return the first observation."""
        ...

    def step(self, command: Command | tuple[float, float], dt: float) -> Observation:
        """Apply ``command`` (SI) for ``dt`` seconds and return the new observation."""
        ...
