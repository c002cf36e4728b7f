"""The built-in world as a simulator: :class:`SimWorld` implements the adapter protocol.

Physics (kinematics and collisions) run at 50 Hz, the camera at 10 Hz: ``step`` cuts
its ``dt`` into 20 ms physics steps (carrying any remainder to the next call) and
takes a frame at each 100 ms camera tick that falls inside it (only the last one if
several do). The observation's ``image`` is always the latest camera frame and
``image_t`` says when it was taken; the frame is rendered when ``image`` is first
read, so a controller that never looks costs no rendering. Frames are read-only. Contact time (sec. 4.1: closer than 18 cm) and the
minimum goal distance are accumulated at the physics rate.
"""

from __future__ import annotations

import math
from pathlib import Path

from imitgp.data.camera import Camera
from imitgp.sim.protocol import CONTACT_DISTANCE_M, Command, Observation, Pose
from imitgp.sim.raycast import Renderer
from imitgp.sim.robot import Collider, integrate, wrap_angle
from imitgp.sim.world import Course, World, load_world

__all__ = ["CAMERA_HZ", "PHYSICS_HZ", "SimWorld"]

PHYSICS_HZ = 50.0
CAMERA_HZ = 10.0


class SimWorld:
    """A world you can drive: the built-in implementation of ``Simulator``.

    Parameters
    ----------
    world : str, Path or World
        Built-in world name, world file, or loaded World.
    size : (width, height)
        Camera image size in pixels.
    hfov_deg : float
        Horizontal field of view in degrees (square pixels: 320x160 at 100 degrees
        gives about 62 degrees vertically).
    camera : bool
        Render images (False: observations carry ``image=None``, for fast tests of
        controllers that do not look).
    physics_hz, camera_hz : float
        Rates of the physics step and of the camera.

    Examples
    --------
    >>> sim = SimWorld("bookshelves")
    >>> obs = sim.reset("a")
    >>> obs = sim.step(Command(0.3, 0.0), 0.1)
    >>> round(obs.t, 2), obs.image.shape
    (0.1, (160, 320))
    """

    def __init__(self, world: str | Path | World, *, size: tuple[int, int] = (320, 160),
                 hfov_deg: float = 100.0, camera: bool = True,
                 physics_hz: float = PHYSICS_HZ, camera_hz: float = CAMERA_HZ) -> None:
        self.world = load_world(world)
        self.courses = tuple(c.name for c in self.world.courses)
        self.camera = Camera.from_hfov(size[0], size[1], hfov_deg)
        self.renderer = Renderer(self.world, self.camera) if camera else None
        self.collider = Collider(self.world)
        self._h = 1.0 / physics_hz
        self._frame_steps = max(round(physics_hz / camera_hz), 1)
        self._course: Course | None = None
        self._pending = 0.0

    # -- protocol -----------------------------------------------------------------

    def reset(self, course: str | Course, *, start: tuple[float, float, float] | None = None) -> Observation:
        """Start ``course`` (a name or a Course); ``start`` overrides its start pose."""
        self._course = course if isinstance(course, Course) else self.world.course(course)
        x, y, yaw = start if start is not None else self._course.start
        self._x, self._y, self._yaw = float(x), float(y), wrap_angle(float(yaw))
        self._v = self._w = 0.0
        self._steps = 0
        self._pending = 0.0
        self._blocked = False
        self.contact_time = 0.0
        self._obstacle = self.collider.obstacle_distance(self._x, self._y)
        self.min_goal_distance = self._goal_distance()
        self._take_image()
        return self._observe()

    def step(self, command: Command | tuple[float, float], dt: float) -> Observation:
        """Drive with ``command`` (forward m/s, yaw rad/s) for ``dt`` s.

        Non-finite commands count as zero; commands are clipped to the robot's limits.
        """
        if self._course is None:
            raise RuntimeError("call reset(course) before step")
        v, w = (command.forward, command.yaw) if isinstance(command, Command) else command
        spec = self.world.robot
        v = _clip(v, spec.max_forward)
        w = _clip(w, spec.max_yaw)
        self._pending += dt
        n = int(self._pending / self._h + 1e-9)
        self._pending -= n * self._h
        tick = None
        self._blocked = False
        for _ in range(n):
            self._physics_step(v, w)
            if self._steps % self._frame_steps == 0:
                tick = (self._x, self._y, self._yaw, self._steps)
        if tick is not None:
            self._take_image(tick)
        return self._observe()

    # -- state ----------------------------------------------------------------------

    @property
    def t(self) -> float:
        """Simulated time in s since the reset."""
        return self._steps * self._h

    @property
    def pose(self) -> Pose:
        """The robot's pose."""
        return Pose(self._x, self._y, self._yaw)

    def _physics_step(self, v: float, w: float) -> None:
        x0, y0, yaw0 = self._x, self._y, self._yaw
        x1, y1, yaw1 = integrate(x0, y0, yaw0, v, w, self._h)
        x, y, blocked = self.collider.move(x0, y0, x1, y1)
        self._x, self._y, self._yaw = x, y, wrap_angle(yaw1)
        self._v = math.hypot(x - x0, y - y0) / self._h * (1.0 if v >= 0 else -1.0)
        self._w = w
        self._blocked |= blocked
        self._steps += 1
        self._obstacle = self.collider.obstacle_distance(x, y)
        if self._obstacle < CONTACT_DISTANCE_M:
            self.contact_time += self._h
        self.min_goal_distance = min(self.min_goal_distance, self._goal_distance())

    def _goal_distance(self) -> float:
        gx, gy = self._course.goal  # type: ignore[union-attr]
        return math.hypot(gx - self._x, gy - self._y)

    def _take_image(self, tick: tuple[float, float, float, int] | None = None) -> None:
        x, y, yaw, steps = tick if tick is not None else (self._x, self._y, self._yaw, self._steps)
        self._image_t = steps * self._h
        self._frame = _Frame(self.renderer, x, y, yaw) if self.renderer is not None else None

    def _observe(self) -> Observation:
        gx, gy = self._course.goal  # type: ignore[union-attr]
        dist = math.hypot(gx - self._x, gy - self._y)
        bearing = wrap_angle(math.atan2(gy - self._y, gx - self._x) - self._yaw)
        return Observation(
            t=self.t,
            image_t=self._image_t,
            pose=self.pose,
            velocity=Command(self._v, self._w),
            target_distance_cm=dist * 100.0,
            target_direction_deg=math.degrees(bearing),
            obstacle_distance_m=self._obstacle,
            blocked=self._blocked,
            goal_reached=dist <= self.world.goal_radius,
            frame=self._frame.get if self._frame is not None else None,
        )


def _clip(value: float, limit: float) -> float:
    value = float(value)
    if not math.isfinite(value):
        return 0.0
    return max(-limit, min(limit, value))


class _Frame:
    """A camera frame rendered on first use (observations of one tick share it)."""

    __slots__ = ("_image", "_pose", "_renderer")

    def __init__(self, renderer: Renderer, x: float, y: float, yaw: float) -> None:
        self._renderer = renderer
        self._pose = (x, y, yaw)
        self._image = None

    def get(self):
        if self._image is None:
            self._image = self._renderer.render(*self._pose)
            self._image.flags.writeable = False
        return self._image
