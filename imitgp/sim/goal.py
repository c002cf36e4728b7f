"""Goal reaching vs contact: a program driving a simulated robot in closed loop (sec. 4.1).

Formula (2), per course: ``G = t_G`` when the goal is reached (at ``t_G`` seconds),
else ``t_max + d_min / V`` with ``d_min`` the closest the robot came to the goal (m)
and ``V = 0.1 m/s``; ``C`` is the time spent closer than 18 cm to an obstacle (s).
The objectives are their means over the courses; both are minimised.

The program drives with its own commands through the adapter protocol only
(:class:`~imitgp.sim.protocol.Simulator`: ``reset``, ``step``): the streaming
controller sees each 10 Hz camera frame with the rotation since the previous one
(the simulator's true heading change, as odometry would give it) and the target's
distance and direction, and its command is held for the five 20 ms physics steps
until the next frame. Contact and the goal distance are read from every physics
step's observation. A course stops once the goal is reached. The same program gives
the same G and C every time: the world, the controller and the order are fixed.

:class:`GoalSpec` is the picklable description (a world and its courses);
:func:`drive` runs one course and keeps the trajectory, for ``imitgp eval --world``,
plots and the viewer.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

import numpy as np

from imitgp.data.camera import MAX_SIDE
from imitgp.errors import ImitgpError, RecipeError, WorldError
from imitgp.evaluate.evaluation import EvaluationSpec, Key, Score, list_of
from imitgp.evaluate.streaming import Controller
from imitgp.program.tree import Program
from imitgp.sim.protocol import CONTACT_DISTANCE_M, Command, Simulator
from imitgp.sim.robot import wrap_angle

__all__ = ["APPROACH_SPEED", "TABLE", "CourseRun", "GoalReaching", "GoalSpec", "course_names", "drive"]

APPROACH_SPEED = 0.1
"""V of formula (2), m/s: a metre short of the goal costs 10 s."""
CAMERA_HZ = 10.0
PHYSICS_HZ = 50.0
OBJECTIVES = ("G", "C")
DETAILS = ("reached",)

TABLE: dict[str, Key] = {
    "world": Key(str, "bookshelves", "The simulated world: a built-in name (imitgp sim list) or a world file, "
                                     "relative to the recipe."),
    "courses": Key(list_of(str), [], "The learning courses (empty: all of the world's)."),
    "validation_courses": Key(list_of(str), [], "Courses scored on the front every generation (names in "
                                                "validation_world)."),
    "validation_world": Key(str, "", "The world of the validation courses (default: world)."),
    "test_courses": Key(list_of(str), [], "Courses scored once at the end by best.json (names in test_world)."),
    "test_world": Key(str, "", "The world of the test courses (default: world; e.g. bookshelves-test, its "
                               "obstacles moved)."),
    "t_max": Key(float, 0.0, "Time limit per course, s (the paper: 30 or 60; 0: each course's own).",
                 minimum=0.0, maximum=3600.0),
    "size": Key(list_of(int), [320, 160], "Camera image size [width, height] (as the program's filters expect)."),
    "hfov": Key(float, 100.0, "Horizontal field of view of the camera, degrees.", minimum=1.0, maximum=179.0),
}
"""The recipe's ``[goal]`` table (a goal phase may override any key)."""


@dataclass
class CourseRun:
    """One course driven by a program.

    Attributes
    ----------
    course : str
    reached : bool
        Whether the goal was reached before ``t_max``.
    time : float
        Seconds driven (``t_G`` when reached, else ``t_max``).
    d_min : float
        Closest distance to the goal, m.
    contact : float
        Seconds closer than 18 cm to an obstacle.
    G, C : float
        Formula (2).
    path : float64[N, 3]
        The pose (x, y m, yaw rad) at every camera frame, then the last one.
    commands : float64[N, 2]
        The program's command at each frame (cm/s, deg/s).
    faults : int
        Frames on which the program gave no finite command (it got (0, 0)).
    frames : list of uint8[H, W], optional
        The camera frames the program saw (with ``keep_frames``).
    """

    course: str
    reached: bool
    time: float
    d_min: float
    contact: float
    G: float
    C: float
    path: np.ndarray = field(repr=False)
    commands: np.ndarray = field(repr=False)
    faults: int = 0
    frames: list | None = field(default=None, repr=False)

    def to_json(self) -> dict:
        return {"course": self.course, "reached": self.reached, "time": self.time, "d_min": self.d_min,
                "contact": self.contact, "G": self.G, "C": self.C, "faults": self.faults}


def drive(program: Program, sim: Simulator, course: str, *, t_max: float, camera=None,
          keep_frames: bool = False, controller: Controller | None = None,
          on_step: Callable[[Controller], None] | None = None, deadline: float | None = None) -> CourseRun:
    """Drive ``course`` for at most ``t_max`` seconds with ``program``'s own commands.

    ``camera`` is the intrinsics of the simulator's images (``sim.camera`` by default);
    ``controller`` may be given (``keep=True`` to see its node outputs) and ``on_step`` is
    called with it after every frame (the viewer collects the outputs there). Past
    ``deadline`` (a ``time.perf_counter()`` value) it raises TimeoutError.
    """
    physics_dt, frame_dt = 1.0 / PHYSICS_HZ, 1.0 / CAMERA_HZ
    substeps = round(PHYSICS_HZ / CAMERA_HZ)
    camera = camera if camera is not None else sim.camera  # type: ignore[attr-defined]
    controller = controller or Controller(program, camera, rotation="none")
    controller.reset()
    obs = sim.reset(course)
    d_min = obs.target_distance_cm / 100.0
    contact, t_goal = 0.0, (0.0 if obs.goal_reached else None)
    path, commands, frames = [], [], []
    previous_yaw = obs.pose.yaw
    for _ in range(round(t_max * CAMERA_HZ)):
        if t_goal is not None:
            break
        if deadline is not None and time.perf_counter() > deadline:
            raise TimeoutError("over the time limit")
        image = obs.image
        if keep_frames:
            frames.append(image)
        rotation = wrap_angle(obs.pose.yaw - previous_yaw)
        previous_yaw = obs.pose.yaw
        path.append((obs.pose.x, obs.pose.y, obs.pose.yaw))
        forward, yaw = controller.step(image, frame_dt, rotation,
                                       (obs.target_distance_cm, obs.target_direction_deg))
        commands.append((forward, yaw))
        if on_step is not None:
            on_step(controller)
        command = Command.from_paper_units(forward, yaw)
        for _ in range(substeps):
            obs = sim.step(command, physics_dt)
            d_min = min(d_min, obs.target_distance_cm / 100.0)
            if obs.obstacle_distance_m < CONTACT_DISTANCE_M:
                contact += physics_dt
            if obs.goal_reached:
                t_goal = obs.t
                break
    path.append((obs.pose.x, obs.pose.y, obs.pose.yaw))
    reached = t_goal is not None
    driven = float(t_goal) if reached else float(t_max)
    G = driven if reached else float(t_max) + d_min / APPROACH_SPEED
    return CourseRun(course, reached, driven, float(d_min), float(contact), float(G), float(contact),
                     np.asarray(path, np.float64), np.asarray(commands, np.float64).reshape(-1, 2),
                     controller.faults, frames if keep_frames else None)


def course_names(world: str | Path, which: str | None) -> tuple[str, tuple[str, ...]]:
    """A world and the course names ``which`` picks: ``learning`` (the world's courses,
    the default), ``test`` (the courses of its ``<world>-test`` sibling, the world then
    being that sibling) or comma-separated names."""
    from imitgp.sim.world import load_world, world_names

    if which in (None, "", "learning"):
        loaded = load_world(world)
        return str(world), tuple(c.name for c in loaded.courses)
    if which == "test":
        name = Path(str(world)).stem if str(world).endswith(".toml") else str(world)
        sibling = f"{name}-test"
        if sibling not in world_names():
            raise WorldError(f"world {name} has no test sibling {sibling!r} (worlds: {', '.join(world_names())}); "
                             "name the courses instead")
        loaded = load_world(sibling)
        return sibling, tuple(c.name for c in loaded.courses)
    names = tuple(n.strip() for n in which.split(",") if n.strip())
    loaded = load_world(world)
    for n in names:
        loaded.course(n)  # WorldError naming the known ones
    return str(world), names


@dataclass(frozen=True)
class GoalSpec(EvaluationSpec):
    """Goal reaching vs contact on some courses of a world.

    Attributes
    ----------
    world : str
        A built-in world name or a world file.
    courses : tuple of str
        The courses driven (their means are the objectives).
    t_max : float or None
        Time limit per course, s (the paper: 30 or 60); None: each course's own.
    size : (width, height)
        Camera image size (the program's filters are in pixels: use the size it was
        evolved for).
    hfov_deg : float
        Horizontal field of view, degrees.
    limits : dict of output to (lo, hi), optional
        The robot's command limits (cm/s, deg/s), set on the program.
    """

    kind: ClassVar[str] = "goal"
    objectives: ClassVar[tuple[str, ...]] = OBJECTIVES
    details: ClassVar[tuple[str, ...]] = DETAILS
    table: ClassVar[str] = "goal"
    TABLE: ClassVar[dict] = TABLE
    select: ClassVar[str] = "G"

    world: str = "bookshelves"
    courses: tuple[str, ...] = ()
    t_max: float | None = None
    size: tuple[int, int] = (320, 160)
    hfov_deg: float = 100.0
    limits: dict | None = None

    def build(self) -> GoalReaching:
        return GoalReaching(self)

    @classmethod
    def check(cls, values, recipe, where: str) -> None:
        if len(values["size"]) != 2 or not all(1 <= v <= MAX_SIDE for v in values["size"]):
            raise RecipeError(f"{where} size must be [width, height] of 1..{MAX_SIDE} pixels, got {values['size']}")
        for world_key, courses_key in (("world", "courses"), ("validation_world", "validation_courses"),
                                       ("test_world", "test_courses")):
            name = values[world_key] or values["world"]
            try:
                world = _world(name, recipe)
            except ImitgpError as error:
                raise RecipeError(f"{where} {world_key}: {error}") from None
            known = [c.name for c in world.courses]
            for course in values[courses_key]:
                if course not in known:
                    raise RecipeError(f"{where} {courses_key}: world {world.name} has no course {course!r} "
                                      f"(courses: {', '.join(known)})")

    @classmethod
    def plan(cls, values, recipe, where: str) -> dict[str, GoalSpec]:
        world = _world_name(values["world"], recipe)
        common = {"t_max": values["t_max"] or None, "size": tuple(values["size"]), "hfov_deg": values["hfov"],
                  "limits": recipe.limits_dict}
        courses = tuple(values["courses"]) or tuple(c.name for c in _world(values["world"], recipe).courses)
        specs = {"train": cls(world=world, courses=courses, **common)}
        for which in ("validation", "test"):
            if values[f"{which}_courses"]:
                other = values[f"{which}_world"] or values["world"]
                specs[which] = cls(world=_world_name(other, recipe), courses=tuple(values[f"{which}_courses"]),
                                   **common)
        return specs

    def camera(self):
        """The camera a program driving here sees."""
        from imitgp.data.camera import Camera

        return Camera.from_hfov(self.size[0], self.size[1], self.hfov_deg)

    def describe(self) -> dict:
        return {"evaluation": self.kind, "world": self.world, "courses": list(self.courses), "t_max": self.t_max,
                "size": list(self.size), "hfov_deg": self.hfov_deg}


def _world_name(value: str, recipe) -> str:
    """A built-in name as is (a misspelt one gets a "did you mean"); a file resolved against the recipe."""
    if "/" not in value and not value.endswith(".toml"):
        return value
    return str(recipe.resolve(value))


def _world(value: str, recipe):
    from imitgp.sim.world import load_world

    return load_world(_world_name(value, recipe))


class GoalReaching:
    """The formula (2) evaluator of a :class:`GoalSpec` (one simulator, reused)."""

    objectives = OBJECTIVES

    def __init__(self, spec: GoalSpec) -> None:
        from imitgp.sim.env import SimWorld

        self.spec = spec
        self.sim = SimWorld(spec.world, size=tuple(spec.size), hfov_deg=spec.hfov_deg)
        known = set(self.sim.courses)
        missing = [c for c in spec.courses if c not in known]
        if missing or not spec.courses:
            raise WorldError(f"world {self.sim.world.name}: no course {missing[0]!r}" if missing else
                             f"world {self.sim.world.name}: a goal evaluation needs at least one course")
        self.limits = dict(spec.limits) if spec.limits else None

    def t_max(self, course: str) -> float:
        return float(self.spec.t_max if self.spec.t_max is not None else self.sim.world.course(course).t_max)

    def runs(self, program: Program, *, keep_frames: bool = False, deadline: float | None = None) -> list[CourseRun]:
        """Drive every course."""
        if self.limits is not None:
            program = program.replace(limits=self.limits)
        return [drive(program, self.sim, c, t_max=self.t_max(c), keep_frames=keep_frames, deadline=deadline)
                for c in self.spec.courses]

    def many(self, programs, *, fit: bool = False, time_limit: float | None = None) -> list[Score]:
        """Score programs one after the other (a program past ``time_limit`` s fails)."""
        return [self(p, fit=fit, time_limit=time_limit) for p in programs]

    def __call__(self, program: Program, *, fit: bool = False, time_limit: float | None = None) -> Score:
        started = time.perf_counter()
        changed = self.limits is not None and dict(program.limits) != self.limits
        kept = program.replace(limits=self.limits) if self.limits is not None else program
        try:
            runs = self.runs(kept, deadline=started + time_limit if time_limit else None)
        except TimeoutError:
            return Score.failed(OBJECTIVES, f"over the time limit of {time_limit:g} s", size=program.size,
                                seconds=time.perf_counter() - started, details=DETAILS)
        except Exception as error:  # noqa: BLE001 - a failing candidate, not a crash
            return Score.failed(OBJECTIVES, f"{type(error).__name__}: {error}", size=program.size,
                                seconds=time.perf_counter() - started, details=DETAILS)
        G = float(np.mean([r.G for r in runs]))
        C = float(np.mean([r.C for r in runs]))
        faults = sum(r.faults for r in runs)
        if not (math.isfinite(G) and math.isfinite(C)):
            return Score.failed(OBJECTIVES, "non-finite G or C", size=program.size, details=DETAILS)
        return Score({"G": G, "C": C}, {"reached": float(sum(r.reached for r in runs))},
                     [r.to_json() | {"faults": faults} for r in runs], program.size,
                     time.perf_counter() - started, None, kept.to_json() if changed else None)
