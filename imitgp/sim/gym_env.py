"""The built-in world as a ``gymnasium.Env`` (optional: ``pip install gymnasium``).

:class:`SimEnv` wraps :class:`imitgp.sim.env.SimWorld` for reinforcement-learning
code and tools that speak gymnasium. Observations are a dict: ``image`` (the camera
frame, uint8[H, W]) and ``target`` (goal distance in cm and direction in degrees,
left positive, as the grammar's terminals see them). Actions are
``[forward m/s, yaw rad/s]`` within the robot's limits; each ``step`` lasts
``control_dt`` s (one camera frame at the default 0.1 s).

Reward (a plain shaping, documented so it is not mistaken for the paper's scores):
progress towards the goal in m, minus ``contact_penalty`` per second spent closer
than 18 cm to an obstacle (sec. 4.1), plus 1 on reaching the goal. An episode
terminates at the goal and is truncated at the course's ``t_max``. ``info`` holds
the pose, the obstacle distance, ``blocked``, and the running contact time and
minimum goal distance from which formula (2)'s G and C follow.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

import numpy as np

try:
    import gymnasium
    from gymnasium import spaces
except ImportError as exc:  # pragma: no cover - exercised only without gymnasium
    raise ImportError("imitgp.sim.gym_env needs gymnasium: pip install gymnasium") from exc

from imitgp.sim.env import SimWorld
from imitgp.sim.protocol import CONTACT_DISTANCE_M, Command, Observation
from imitgp.sim.world import World

__all__ = ["SimEnv", "register"]

ENV_ID = "imitgp/Sim-v0"


class SimEnv(gymnasium.Env):
    """A course of a built-in world as a gymnasium environment.

    Parameters
    ----------
    world : str, Path or World
        The world.
    course : str, optional
        Course to drive; default: a course drawn at each reset from the env's RNG.
    size : (width, height)
        Camera image size.
    hfov_deg : float
        Horizontal field of view in degrees.
    control_dt : float
        Seconds per step.
    contact_penalty : float
        Reward lost per second of contact.
    render_mode : {None, "rgb_array"}
        ``render()`` returns the camera frame as RGB.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, world: str | Path | World = "bookshelves", *, course: str | None = None,
                 size: tuple[int, int] = (320, 160), hfov_deg: float = 100.0,
                 control_dt: float = 0.1, contact_penalty: float = 0.5,
                 render_mode: str | None = None) -> None:
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.sim = SimWorld(world, size=size, hfov_deg=hfov_deg)
        if course is not None:
            self.sim.world.course(course)              # WorldError if unknown
        self.course = course
        self.control_dt = float(control_dt)
        self.contact_penalty = float(contact_penalty)
        self.render_mode = render_mode
        spec = self.sim.world.robot
        self.action_space = spaces.Box(np.array([-spec.max_forward, -spec.max_yaw], np.float32),
                                       np.array([spec.max_forward, spec.max_yaw], np.float32))
        self.observation_space = spaces.Dict({
            "image": spaces.Box(0, 255, (size[1], size[0]), np.uint8),
            "target": spaces.Box(np.array([0.0, -180.0], np.float32),
                                 np.array([np.inf, 180.0], np.float32)),
        })
        self._obs: Observation | None = None
        self._t_max = 0.0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        name = (options or {}).get("course", self.course)
        if name is None:
            name = self.sim.courses[int(self.np_random.integers(len(self.sim.courses)))]
        self._t_max = self.sim.world.course(name).t_max
        self._obs = self.sim.reset(name)
        return self._observation(), self._info()

    def step(self, action):
        if self._obs is None:
            raise RuntimeError("call reset() before step()")
        before = self._obs.target_distance_cm / 100.0
        contact_before = self.sim.contact_time
        forward, yaw = (float(v) for v in np.asarray(action, dtype=np.float64).reshape(2))
        self._obs = obs = self.sim.step(Command(forward, yaw), self.control_dt)
        reward = before - obs.target_distance_cm / 100.0
        reward -= self.contact_penalty * (self.sim.contact_time - contact_before)
        terminated = obs.goal_reached
        if terminated:
            reward += 1.0
        truncated = not terminated and obs.t >= self._t_max - 1e-9
        return self._observation(), float(reward), terminated, truncated, self._info()

    def render(self):
        if self.render_mode != "rgb_array" or self._obs is None:
            return None
        return np.repeat(self._obs.image[:, :, None], 3, axis=2)

    def _observation(self) -> dict[str, np.ndarray]:
        obs = self._obs
        return {"image": obs.image,
                "target": np.array([obs.target_distance_cm, obs.target_direction_deg], np.float32)}

    def _info(self) -> dict[str, Any]:
        obs = self._obs
        return {"t": obs.t, "pose": (obs.pose.x, obs.pose.y, obs.pose.yaw),
                "obstacle_distance_m": obs.obstacle_distance_m, "blocked": obs.blocked,
                "contact": obs.obstacle_distance_m < CONTACT_DISTANCE_M,
                "contact_time": self.sim.contact_time, "min_goal_distance": self.sim.min_goal_distance}


def register() -> None:
    """Register ``imitgp/Sim-v0`` with gymnasium (``gymnasium.make("imitgp/Sim-v0", world=...)``)."""
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point="imitgp.sim.gym_env:SimEnv")
