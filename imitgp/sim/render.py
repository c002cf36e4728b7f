"""Pictures of a world: a top-down map and the camera's view at a course's start.

``render_map`` draws walls, boxes and courses (start disc with a heading tick, goal
cross with the goal radius, course name), optionally with the path the expert drives;
``render_view`` writes the camera image the robot sees at a course's start. Both
write PNG files and return the image. x grows to the right and y upwards on the map.
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np

from imitgp.data.camera import Camera
from imitgp.errors import WorldError
from imitgp.sim.world import World, load_world

__all__ = ["map_image", "map_pixels", "render_map", "render_tracks", "render_view", "view_image"]

_COLOURS = [(200, 80, 40), (40, 140, 40), (30, 60, 210), (160, 40, 160), (20, 150, 190),
            (120, 120, 20), (90, 90, 200), (40, 110, 140)]


def _world(world: str | Path | World) -> World:
    return load_world(world)


_PAD = 0.3  # m of margin around the world on the map


def _scale(w: World, px_per_m: float) -> float:
    xmin, _, xmax, _ = w.bounds()
    return min(px_per_m, 2000.0 / (xmax - xmin + 2 * _PAD))


def map_pixels(world: str | Path | World, xy: np.ndarray, *, px_per_m: float = 100.0) -> np.ndarray:
    """Map-image pixel coordinates (x right, y down) of world points ``xy`` (m), as
    :func:`map_image` draws them at the same ``px_per_m``."""
    w = _world(world)
    xmin, _, _, ymax = w.bounds()
    scale = _scale(w, px_per_m)
    xy = np.asarray(xy, np.float64).reshape(-1, 2)
    return np.stack([(xy[:, 0] - xmin + _PAD) * scale, (ymax + _PAD - xy[:, 1]) * scale], axis=1)


def map_image(world: str | Path | World, *, px_per_m: float = 100.0, expert: bool = False,
              seed: int = 0, tracks: dict[str, np.ndarray] | None = None,
              courses: tuple[str, ...] | None = None) -> np.ndarray:
    """Top-down BGR map of a world.

    Parameters
    ----------
    world : str, Path or World
        The world.
    px_per_m : float
        Scale in pixels per metre (large worlds are drawn smaller so the picture
        stays under about 2000 pixels wide).
    expert : bool
        Also draw the trajectory the expert drives on each course.
    seed : int
        Seed of the expert's command noise.
    tracks : dict of course name to float[N, 2+], optional
        Paths (x, y in m) to draw over the map, each in its course's colour (a
        program's trajectories: ``imitgp eval --world --plot``).
    courses : tuple of str, optional
        Draw only these courses (default: all).
    """
    w = _world(world)
    xmin, ymin, xmax, ymax = w.bounds()
    pad = _PAD
    px_per_m = _scale(w, px_per_m)
    width = int((xmax - xmin + 2 * pad) * px_per_m)
    height = int((ymax - ymin + 2 * pad) * px_per_m)
    shift = 4

    def pt(x: float, y: float) -> tuple[int, int]:
        return (round((x - xmin + pad) * px_per_m * 16),
                round((ymax + pad - y) * px_per_m * 16))

    img = np.full((height, width, 3), 245, np.uint8)
    for box in w.boxes:
        poly = np.array([pt(*c) for c in box.corners()], np.int32)
        cv2.fillPoly(img, [poly], (150, 150, 150), cv2.LINE_AA, shift)
        cv2.polylines(img, [poly], True, (60, 60, 60), 1, cv2.LINE_AA, shift)
    for wall in w.walls:
        poly = np.array([pt(*p) for p in wall.points], np.int32)
        cv2.polylines(img, [poly], False, (0, 0, 0), max(2, int(px_per_m * 0.05)), cv2.LINE_AA, shift)
    if expert:
        for k, course in enumerate(w.courses):
            xy = _expert_track(w, course, seed)
            poly = np.array([pt(x, y) for x, y in xy], np.int32)
            cv2.polylines(img, [poly], False, _COLOURS[k % len(_COLOURS)], 1, cv2.LINE_AA, shift)
    colours = {c.name: _COLOURS[k % len(_COLOURS)] for k, c in enumerate(w.courses)}
    for name, xy in (tracks or {}).items():
        poly = np.array([pt(x, y) for x, y in np.asarray(xy)[:, :2]], np.int32)
        cv2.polylines(img, [poly], False, colours.get(name, (0, 0, 0)), 2, cv2.LINE_AA, shift)
        cv2.circle(img, tuple(int(v) for v in poly[-1]), int(w.robot.radius * px_per_m * 16),
                   colours.get(name, (0, 0, 0)), 1, cv2.LINE_AA, shift)
    r_px = w.robot.radius * px_per_m
    for course in w.courses:
        if courses is not None and course.name not in courses:
            continue
        colour = colours[course.name]
        sx, sy, yaw = course.start
        cv2.circle(img, pt(sx, sy), int(r_px * 16), colour, 2, cv2.LINE_AA, shift)
        tip = pt(sx + 1.6 * w.robot.radius * math.cos(yaw), sy + 1.6 * w.robot.radius * math.sin(yaw))
        cv2.line(img, pt(sx, sy), tip, colour, 2, cv2.LINE_AA, shift)
        gx, gy = course.goal
        d = 0.12
        cv2.line(img, pt(gx - d, gy - d), pt(gx + d, gy + d), colour, 2, cv2.LINE_AA, shift)
        cv2.line(img, pt(gx - d, gy + d), pt(gx + d, gy - d), colour, 2, cv2.LINE_AA, shift)
        cv2.circle(img, pt(gx, gy), int(w.goal_radius * px_per_m * 16), colour, 1, cv2.LINE_AA, shift)
        label = (int(pt(sx, sy)[0] / 16 + r_px + 2), int(pt(sx, sy)[1] / 16 - r_px))
        cv2.putText(img, course.name, label, cv2.FONT_HERSHEY_SIMPLEX, 0.45, colour, 1, cv2.LINE_AA)
    cv2.putText(img, f"{w.name}  (1 m = {px_per_m:.0f} px)", (6, height - 8),
                cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    return img


def _expert_track(w: World, course, seed: int) -> np.ndarray:
    from imitgp.sim.env import SimWorld
    from imitgp.sim.expert import Expert

    sim = SimWorld(w, camera=False)
    expert = Expert(w, course, rng=np.random.default_rng([seed, 0]), collider=sim.collider)
    obs = sim.reset(course)
    expert.start(obs.pose)
    track = [(obs.pose.x, obs.pose.y)]
    while not obs.goal_reached and obs.t < course.t_max:
        obs = sim.step(expert.command(obs.pose, 0.1), 0.1)
        track.append((obs.pose.x, obs.pose.y))
    return np.array(track)


def view_image(world: str | Path | World, course: str, *, size: tuple[int, int] = (320, 160),
               hfov_deg: float = 100.0) -> np.ndarray:
    """The camera image (uint8[height, width]) at the start of ``course``."""
    from imitgp.sim.raycast import Renderer

    w = _world(world)
    start = w.course(course).start
    return Renderer(w, Camera.from_hfov(size[0], size[1], hfov_deg)).render(*start)


def render_map(world: str | Path | World, path: str | Path, *, expert: bool = False,
               px_per_m: float = 100.0) -> np.ndarray:
    """Write the top-down map of ``world`` to the PNG ``path``; returns the image."""
    img = map_image(world, px_per_m=px_per_m, expert=expert)
    _write(path, img)
    return img


def render_view(world: str | Path | World, course: str, path: str | Path, *,
                size: tuple[int, int] = (320, 160), hfov_deg: float = 100.0) -> np.ndarray:
    """Write the camera view at the start of ``course`` to the PNG ``path``; returns it."""
    img = view_image(world, course, size=size, hfov_deg=hfov_deg)
    _write(path, img)
    return img


def render_tracks(world: str | Path | World, runs, path: str | Path, *, title: str = "",
                  px_per_m: float = 100.0) -> np.ndarray:
    """The map with each course's trajectory (``CourseRun``s of :func:`imitgp.sim.goal.drive`)
    and a legend of reached / G / C per course, as the paper's Figs. 9-12; written to PNG."""
    w = _world(world)
    img = map_image(w, px_per_m=px_per_m, tracks={r.course: r.path for r in runs},
                    courses=tuple(r.course for r in runs))
    colours = {c.name: _COLOURS[k % len(_COLOURS)] for k, c in enumerate(w.courses)}
    lines = [title] if title else []
    lines += [f"{r.course}: {'reached in ' + format(r.time, '.1f') + ' s' if r.reached else 'not reached'}"
              f", G {r.G:.1f}, C {r.C:.1f} s" for r in runs]
    panel = np.full((18 * len(lines) + 8, img.shape[1], 3), 255, np.uint8)
    for k, line in enumerate(lines):
        colour = (0, 0, 0) if title and k == 0 else colours.get(runs[k - bool(title)].course, (0, 0, 0))
        cv2.putText(panel, line, (6, 18 * k + 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, colour, 1, cv2.LINE_AA)
    img = np.vstack([panel, img])
    _write(path, img)
    return img


IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp")


def check_image_path(path: str | Path) -> Path:
    """``path`` if OpenCV writes images of its type; WorldError otherwise."""
    path = Path(path)
    if path.suffix.lower() not in IMAGE_SUFFIXES:
        raise WorldError(f"{path}: not an image file name; use one of {', '.join(IMAGE_SUFFIXES)}")
    return path


def _write(path: str | Path, img: np.ndarray) -> None:
    """Write the image atomically (a temporary of the same type, then renamed)."""
    from imitgp._files import atomic_write_with

    path = check_image_path(path)
    path.parent.mkdir(parents=True, exist_ok=True)

    def write(target: Path) -> None:
        # encoded in memory, written by Python: a full disk is an OSError naming the file,
        # not libpng's message on stderr
        try:
            encoded, data = cv2.imencode(path.suffix.lower(), img)
        except cv2.error:
            encoded = False
        if not encoded:
            raise WorldError(f"{path}: OpenCV could not encode the image")
        target.write_bytes(data.tobytes())

    atomic_write_with(path, write, keep_suffix=True)
