"""World files of the built-in simulator: schema, loading and validation.

A world is a TOML data file (never code) describing a 2.5D scene: wall polylines of
one height that reach the ceiling, boxes (bookshelves, blocks) of one lower height,
floor and surface textures, the robot, and named *courses* (start pose, goal point)
for the goal-reaching evaluation (Barate & Manzanera 2009, sec. 4.1). Built-in worlds
live in ``imitgp/sim/worlds/*.toml`` and are found by name; any other path is read as
a file. Every error names the file and the key, in one line
(:class:`imitgp.errors.WorldError`).

Conventions: x, y in metres, yaw in radians counter-clockwise (left) from +x; files
give yaw in degrees (``*_deg`` keys).
"""

from __future__ import annotations

import difflib
import itertools
import math
import tomllib
from importlib import resources
from importlib.resources.abc import Traversable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from imitgp.errors import WorldError
from imitgp.sim.geometry import clearance

__all__ = [
    "FLOOR_TEXTURES",
    "SURFACE_TEXTURES",
    "WORLDS_DIR",
    "Box",
    "Course",
    "RobotSpec",
    "Wall",
    "World",
    "load_world",
    "world_names",
]

WORLDS_DIR = resources.files("imitgp.sim") / "worlds"  # package data, in any install
SURFACE_TEXTURES = ("brick", "bookshelf", "plain", "noise", "plaster", "door", "wood")
FLOOR_TEXTURES = ("tiles", "carpet", "lino")

_WORLD_KEYS = {
    "name", "description", "seed", "wall_height", "box_height", "floor",
    "floor_texel_m", "ceiling_brightness", "goal_radius", "expert_speed",
}
_ROBOT_KEYS = {"radius", "camera_height", "max_forward", "max_yaw"}
_WALL_KEYS = {"points", "texture", "closed"}
_BOX_KEYS = {"center", "size", "yaw_deg", "texture"}
_COURSE_KEYS = {"name", "start", "start_yaw_deg", "goal", "t_max"}
_DEMO_KEYS = {"jitter_xy", "jitter_yaw_deg"}
_TOP_KEYS = {"world", "robot", "walls", "boxes", "courses", "demos"}


@dataclass(frozen=True)
class RobotSpec:
    """The simulated robot (defaults: a Pioneer 3-DX with a camera on top).

    Attributes
    ----------
    radius : float
        Radius of the robot's collision disc in m (a 3-DX is 0.455 x 0.381 m).
    camera_height : float
        Height of the camera's optical centre above the floor in m.
    max_forward : float
        Largest forward speed magnitude in m/s; commands are clipped to it.
    max_yaw : float
        Largest yaw rate magnitude in rad/s; commands are clipped to it.
    """

    radius: float = 0.25
    camera_height: float = 0.3
    max_forward: float = 1.2
    max_yaw: float = math.radians(300.0)


@dataclass(frozen=True)
class Wall:
    """A wall polyline, full height (floor to ceiling).

    Attributes
    ----------
    points : tuple of (x, y)
        Vertices in m; consecutive vertices are joined.
    texture : str
        Surface texture kind (one of ``SURFACE_TEXTURES``).
    """

    points: tuple[tuple[float, float], ...]
    texture: str = "brick"


@dataclass(frozen=True)
class Box:
    """A rectangular obstacle standing on the floor (``World.box_height`` tall).

    Attributes
    ----------
    center : (x, y)
        Centre in m.
    size : (length, depth)
        Extent in m along its own x and y axes.
    yaw : float
        Rotation in rad, counter-clockwise.
    texture : str
        Surface texture kind of its faces.
    """

    center: tuple[float, float]
    size: tuple[float, float]
    yaw: float = 0.0
    texture: str = "bookshelf"

    def corners(self) -> np.ndarray:
        """Corners in m, counter-clockwise, as float64[4, 2]."""
        hx, hy = self.size[0] / 2.0, self.size[1] / 2.0
        local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        rot = np.array([[c, -s], [s, c]])
        return local @ rot.T + np.asarray(self.center)


@dataclass(frozen=True)
class Course:
    """A course: where the robot starts and the point it must reach (sec. 4.1).

    Attributes
    ----------
    name : str
        Name, unique in its world.
    start : (x, y, yaw)
        Start pose: m, m, rad.
    goal : (x, y)
        Goal point in m.
    t_max : float
        Time limit in s (the paper uses 30 or 60 s).
    """

    name: str
    start: tuple[float, float, float]
    goal: tuple[float, float]
    t_max: float = 60.0


@dataclass(frozen=True)
class World:
    """A validated world. Build with :func:`load_world`.

    Attributes
    ----------
    name, description : str
        Identification.
    source : str
        The file it was loaded from.
    seed : int
        Seed of the procedural textures.
    wall_height, box_height : float
        Heights in m; the ceiling is at ``wall_height``.
    floor : str
        Floor texture kind (one of ``FLOOR_TEXTURES``).
    floor_texel_m : float
        Size of one floor-texture texel in m.
    ceiling_brightness : float
        Mean ceiling gray level (0-255).
    goal_radius : float
        A goal counts as reached within this distance in m.
    expert_speed : float
        Cruise speed of the expert in m/s.
    robot : RobotSpec
        The robot.
    walls, boxes, courses : tuple
        Scene content; courses keep the file's order.
    jitter_xy, jitter_yaw : float
        Start perturbation of repeated demonstration clips (m, rad; standard deviations).
    """

    name: str
    description: str
    source: str
    seed: int
    wall_height: float
    box_height: float
    floor: str
    floor_texel_m: float
    ceiling_brightness: float
    goal_radius: float
    expert_speed: float
    robot: RobotSpec
    walls: tuple[Wall, ...]
    boxes: tuple[Box, ...]
    courses: tuple[Course, ...]
    jitter_xy: float = 0.1
    jitter_yaw: float = math.radians(4.0)

    def course(self, name: str) -> Course:
        """The course called ``name``; raises WorldError naming the known ones."""
        for c in self.courses:
            if c.name == name:
                return c
        known = ", ".join(c.name for c in self.courses)
        raise WorldError(f"world {self.name}: no course {name!r}; courses are {known}")

    def segments(self) -> tuple[np.ndarray, np.ndarray, list[str], list[str]]:
        """All obstacle segments.

        Returns
        -------
        walls, boxes : float64[N, 4]
            Segments (x0, y0, x1, y1) in m of walls and of box faces.
        wall_textures, box_textures : list of str
            Texture kind of each segment.
        """
        ws, wt = [], []
        for wall in self.walls:
            for a, b in zip(wall.points[:-1], wall.points[1:]):
                ws.append((*a, *b))
                wt.append(wall.texture)
        bs, bt = [], []
        for box in self.boxes:
            c = box.corners()
            for i in range(4):
                bs.append((*c[i], *c[(i + 1) % 4]))
                bt.append(box.texture)
        return (np.array(ws, dtype=np.float64).reshape(-1, 4),
                np.array(bs, dtype=np.float64).reshape(-1, 4), wt, bt)

    def bounds(self) -> tuple[float, float, float, float]:
        """Bounding box (xmin, ymin, xmax, ymax) in m of all walls and boxes."""
        walls, boxes, _, _ = self.segments()
        pts = np.concatenate([walls, boxes]).reshape(-1, 2)
        return (float(pts[:, 0].min()), float(pts[:, 1].min()),
                float(pts[:, 0].max()), float(pts[:, 1].max()))


def world_names() -> list[str]:
    """Names of the built-in worlds, sorted."""
    return sorted(p.name[:-5] for p in WORLDS_DIR.iterdir() if p.name.endswith(".toml"))


def load_world(world: str | Path | World) -> World:
    """Load and validate a world.

    Parameters
    ----------
    world : str, Path or World
        A built-in name (``"corridor"``), a path to a TOML world file, or a World
        (returned unchanged).

    Returns
    -------
    World

    Raises
    ------
    WorldError
        The file is missing, not TOML, or breaks the schema (one line, naming the
        file and key).
    """
    if isinstance(world, World):
        return world
    path = _resolve(world)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise WorldError(f"world {path.name}: not valid TOML: {exc}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise WorldError(f"world {path.name}: cannot read: {exc}") from None
    return _parse(data, path)


def _resolve(world: str | Path) -> Path | Traversable:
    text = str(world)
    if isinstance(world, str) and "/" not in text and not text.endswith(".toml"):
        path = WORLDS_DIR / f"{text}.toml"
        if not path.is_file():
            names = world_names()
            hint = difflib.get_close_matches(text, names, n=1)
            tip = f"did you mean {hint[0]}?" if hint else f"built-in worlds: {', '.join(names)}"
            raise WorldError(f"world {text!r} is not a built-in world or a file; {tip}")
        return path
    path = Path(world)
    if not path.is_file():
        raise WorldError(f"world file {path} does not exist")
    return path


# -- validation helpers ---------------------------------------------------------


class _Ctx:
    """Error context: the file name, for messages."""

    def __init__(self, path: Path) -> None:
        self.file = path.name

    def fail(self, where: str, msg: str) -> WorldError:
        return WorldError(f"world {self.file}: {where} {msg}")

    def keys(self, table: Any, allowed: set[str], where: str) -> dict:
        if not isinstance(table, dict):
            raise self.fail(where, "must be a table")
        for key in table:
            if key not in allowed:
                hint = difflib.get_close_matches(key, sorted(allowed), n=1)
                tip = f"; did you mean {hint[0]}?" if hint else f"; keys are {', '.join(sorted(allowed))}"
                raise self.fail(where, f"{key} is not a key{tip}")
        return table

    def number(self, table: dict, key: str, where: str, default: float | None = None,
               lo: float = -math.inf, hi: float = math.inf) -> float:
        if key not in table:
            if default is None:
                raise self.fail(where, f"{key} is missing")
            return default
        value = table[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise self.fail(where, f"{key} must be a number, got {value!r}")
        if not lo <= value <= hi:
            raise self.fail(where, f"{key} = {value} is out of range [{lo}, {hi}]")
        return float(value)

    def point(self, value: Any, where: str, key: str, n: int = 2) -> tuple[float, ...]:
        ok = (isinstance(value, list) and len(value) == n
              and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                      and math.isfinite(v) for v in value))
        if not ok:
            raise self.fail(where, f"{key} must be a list of {n} numbers, got {value!r}")
        return tuple(float(v) for v in value)

    def choice(self, table: dict, key: str, where: str, options: tuple[str, ...],
               default: str) -> str:
        value = table.get(key, default)
        if value not in options:
            raise self.fail(where, f"{key} = {value!r} is not one of {', '.join(options)}")
        return value


def _parse(data: dict, path: Path) -> World:
    ctx = _Ctx(path)
    ctx.keys(data, _TOP_KEYS, "top level:")
    head = ctx.keys(data.get("world", {}), _WORLD_KEYS, "[world]")
    name = head.get("name", path.stem)
    if not isinstance(name, str) or not name:
        raise ctx.fail("[world]", f"name must be a non-empty string, got {name!r}")
    seed = head.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise ctx.fail("[world]", f"seed must be a non-negative integer, got {seed!r}")
    robot = _parse_robot(ctx, data.get("robot", {}))
    wall_h = ctx.number(head, "wall_height", "[world]", 2.5, 0.5, 20.0)
    box_h = ctx.number(head, "box_height", "[world]", 1.6, 0.0, 20.0)
    if not robot.camera_height < box_h <= wall_h:
        raise ctx.fail("[world]", f"box_height = {box_h} must be above the camera "
                       f"({robot.camera_height} m) and at most wall_height ({wall_h} m)")
    if robot.camera_height >= wall_h:
        raise ctx.fail("[robot]", "camera_height must be below wall_height")
    walls = tuple(_parse_wall(ctx, w, i) for i, w in enumerate(_array(ctx, data, "walls")))
    if not walls:
        raise ctx.fail("top level:", "walls is missing (a world needs at least one [[walls]])")
    boxes = tuple(_parse_box(ctx, b, i) for i, b in enumerate(_array(ctx, data, "boxes")))
    demos = ctx.keys(data.get("demos", {}), _DEMO_KEYS, "[demos]")
    world = World(
        name=name,
        description=str(head.get("description", "")),
        source=str(path),
        seed=seed,
        wall_height=wall_h,
        box_height=box_h,
        floor=ctx.choice(head, "floor", "[world]", FLOOR_TEXTURES, "tiles"),
        floor_texel_m=ctx.number(head, "floor_texel_m", "[world]", 0.01, 0.002, 0.2),
        ceiling_brightness=ctx.number(head, "ceiling_brightness", "[world]", 200.0, 0.0, 255.0),
        goal_radius=ctx.number(head, "goal_radius", "[world]", 0.3, 0.01, 5.0),
        expert_speed=ctx.number(head, "expert_speed", "[world]", 0.3, 0.01, robot.max_forward),
        robot=robot,
        walls=walls,
        boxes=boxes,
        courses=(),
        jitter_xy=ctx.number(demos, "jitter_xy", "[demos]", 0.1, 0.0, 2.0),
        jitter_yaw=math.radians(ctx.number(demos, "jitter_yaw_deg", "[demos]", 4.0, 0.0, 90.0)),
    )
    courses = tuple(_parse_course(ctx, c, i, world) for i, c in enumerate(_array(ctx, data, "courses")))
    names = [c.name for c in courses]
    for n in names:
        if names.count(n) > 1:
            raise ctx.fail("[[courses]]", f"name {n!r} is used twice")
    return replace(world, courses=courses)


def _array(ctx: _Ctx, data: dict, key: str) -> list:
    value = data.get(key, [])
    if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
        raise ctx.fail("top level:", f"{key} must be an array of tables ([[{key}]])")
    return value


def _parse_robot(ctx: _Ctx, table: Any) -> RobotSpec:
    t = ctx.keys(table, _ROBOT_KEYS, "[robot]")
    d = RobotSpec()
    return RobotSpec(
        radius=ctx.number(t, "radius", "[robot]", d.radius, 0.01, 2.0),
        camera_height=ctx.number(t, "camera_height", "[robot]", d.camera_height, 0.01, 10.0),
        max_forward=ctx.number(t, "max_forward", "[robot]", d.max_forward, 0.01, 10.0),
        max_yaw=ctx.number(t, "max_yaw", "[robot]", d.max_yaw, 0.01, 50.0),
    )


def _parse_wall(ctx: _Ctx, table: dict, i: int) -> Wall:
    where = f"[[walls]] #{i + 1}"
    t = ctx.keys(table, _WALL_KEYS, where)
    raw = t.get("points")
    if not isinstance(raw, list) or len(raw) < 2:
        raise ctx.fail(where, "points must be a list of at least 2 [x, y] points")
    pts = [ctx.point(p, where, "points") for p in raw]
    closed = t.get("closed", False)
    if not isinstance(closed, bool):
        raise ctx.fail(where, f"closed must be true or false, got {closed!r}")
    if closed:
        pts.append(pts[0])
    for a, b in itertools.pairwise(pts):
        if a == b:
            raise ctx.fail(where, f"points has a zero-length segment at {list(a)}")
    texture = ctx.choice(t, "texture", where, SURFACE_TEXTURES, "brick")
    return Wall(points=tuple(pts), texture=texture)  # type: ignore[arg-type]


def _parse_box(ctx: _Ctx, table: dict, i: int) -> Box:
    where = f"[[boxes]] #{i + 1}"
    t = ctx.keys(table, _BOX_KEYS, where)
    if "center" not in t or "size" not in t:
        raise ctx.fail(where, "center and size are required")
    center = ctx.point(t["center"], where, "center")
    size = ctx.point(t["size"], where, "size")
    if min(size) <= 0.0:
        raise ctx.fail(where, f"size must be positive, got {list(size)}")
    yaw = math.radians(ctx.number(t, "yaw_deg", where, 0.0, -360.0, 360.0))
    texture = ctx.choice(t, "texture", where, SURFACE_TEXTURES, "bookshelf")
    return Box(center=center, size=size, yaw=yaw, texture=texture)  # type: ignore[arg-type]


def _parse_course(ctx: _Ctx, table: dict, i: int, world: World) -> Course:
    where = f"[[courses]] #{i + 1}"
    t = ctx.keys(table, _COURSE_KEYS, where)
    name = t.get("name")
    if not isinstance(name, str) or not name:
        raise ctx.fail(where, f"name must be a non-empty string, got {name!r}")
    where = f"course {name!r}:"
    for key in ("start", "goal"):
        if key not in t:
            raise ctx.fail(where, f"{key} is missing")
    sx, sy = ctx.point(t["start"], where, "start")
    gx, gy = ctx.point(t["goal"], where, "goal")
    yaw = math.radians(ctx.number(t, "start_yaw_deg", where, 0.0, -360.0, 360.0))
    t_max = ctx.number(t, "t_max", where, 60.0, 0.1, 3600.0)
    walls, boxes, _, _ = world.segments()
    segs = np.concatenate([walls, boxes])
    for key, (x, y) in (("start", (sx, sy)), ("goal", (gx, gy))):
        gap = clearance(segs, x, y) - world.robot.radius
        if gap < 0.0 or any(_inside(box, x, y) for box in world.boxes):
            raise ctx.fail(where, f"{key} = [{x}, {y}] puts the robot inside an obstacle "
                           f"(the robot's radius is {world.robot.radius} m)")
    return Course(name=name, start=(sx, sy, yaw), goal=(gx, gy), t_max=t_max)


def _inside(box: Box, x: float, y: float) -> bool:
    """Whether (x, y) lies inside the box."""
    c, s = math.cos(box.yaw), math.sin(box.yaw)
    dx, dy = x - box.center[0], y - box.center[1]
    return abs(c * dx + s * dy) <= box.size[0] / 2 and abs(-s * dx + c * dy) <= box.size[1] / 2
