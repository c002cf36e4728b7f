"""Expert demonstrations recorded as a standard imitgp dataset (sec. 4.2, 6.1).

:func:`record_demonstrations` drives the expert (:mod:`imitgp.sim.expert`) on a
world's courses and writes what a hand-guided robot would have recorded: the camera
at 10 Hz (``/camera/image_raw``, mono8), the command decided at each frame
(``/cmd_vel``, same time stamp as the frame), odometry at the 50 Hz physics rate
(``/odom``), the course's goal at each frame (``/goal``), and one clip per drive.

Clip *k* drives course ``courses[k % n]``; its first pass uses the course's start
pose, later passes a start perturbed by gaussian jitter (the world's ``[demos]``
``jitter_xy`` m and ``jitter_yaw_deg``). A clip ends when the goal is reached, at
the course's ``t_max``, or after ``seconds``. Clips follow one another on one time
line with a 1 s gap. Everything random comes from ``numpy.random.default_rng([seed,
k])``, so the same arguments give the same file, bit for bit.
"""

from __future__ import annotations

import pathlib
from collections.abc import Callable

import numpy as np

from imitgp.data.camera import Camera
from imitgp.data.writer import DatasetWriter
from imitgp.errors import WorldError
from imitgp.sim.env import CAMERA_HZ, PHYSICS_HZ, SimWorld
from imitgp.sim.expert import Expert, ExpertConfig
from imitgp.sim.protocol import Pose
from imitgp.sim.world import Course, load_world

__all__ = ["record_demonstrations"]

_GAP_NS = 1_000_000_000
_FRAME_NS = round(1e9 / CAMERA_HZ)
_PHYS_NS = round(1e9 / PHYSICS_HZ)
_START_CLEARANCE = 0.22      # m: a jittered start must leave the outline this far from obstacles


def record_demonstrations(
    world: str | pathlib.Path,
    output: pathlib.Path,
    *,
    courses: list[str] | None = None,
    clips: int | None = None,
    seconds: float | None = None,
    seed: int = 0,
    size: tuple[int, int] = (320, 160),
    hfov_deg: float = 100.0,
    progress: Callable[[int, int], None] | None = None,
) -> dict:
    """Drive the expert on a world's courses and write the standard dataset.

    Parameters
    ----------
    world : str or Path
        Built-in world name (``"corridor"``) or world file.
    output : Path
        The MCAP file to write.
    courses : list of str, optional
        Course names to drive (default: all, in file order).
    clips : int, optional
        Number of clips (default: one per course); courses are cycled, repeated
        passes start from jittered poses.
    seconds : float, optional
        Length of each clip in s (default: until the goal or the course's t_max).
    seed : int
        Seed of the start jitter and of the command noise.
    size : (width, height)
        Image size in pixels.
    hfov_deg : float
        Horizontal field of view in degrees.
    progress : callable, optional
        Called as ``progress(done, total)`` after each clip.

    Returns
    -------
    dict
        ``{"world", "path", "clips", "frames", "seconds"}``: the world name, the file,
        the number of clips and frames written, and the simulated seconds recorded.

    Raises
    ------
    WorldError
        Unknown world or course, or a bad clip count or length.
    """
    w = load_world(world)
    names = list(courses) if courses else [c.name for c in w.courses]
    chosen = [w.course(n) for n in names]
    if not chosen:
        raise WorldError(f"world {w.name}: no courses to record")
    total = len(chosen) if clips is None else int(clips)
    if total < 1:
        raise WorldError(f"record: clips must be at least 1, got {clips}")
    if seconds is not None and not seconds > 0:
        raise WorldError(f"record: seconds must be positive, got {seconds}")
    sim = SimWorld(w, size=size, hfov_deg=hfov_deg)
    camera = Camera.from_hfov(size[0], size[1], hfov_deg)
    experts: dict[str, Expert] = {}
    frames = 0
    t0_ns = _GAP_NS
    source = f"imitgp sim {w.name} expert seed={seed} courses={','.join(names)}"
    with DatasetWriter(output, camera=camera, source=source) as writer:
        for k in range(total):
            course = chosen[k % len(chosen)]
            rng = np.random.default_rng([seed, k])
            if course.name not in experts:
                experts[course.name] = Expert(w, course, rng=rng, config=ExpertConfig(),
                                              collider=sim.collider)
            expert = experts[course.name]
            expert.rng = rng
            start = course.start if k < len(chosen) else _jitter(sim, course, rng)
            n, end_ns = _drive(sim, expert, course, start, seconds, writer, t0_ns)
            writer.add_clip(f"{k:03d}-{course.name}", t0_ns, end_ns)
            frames += n
            t0_ns = end_ns + _GAP_NS
            if progress is not None:
                progress(k + 1, total)
    return {"world": w.name, "path": str(output), "clips": total, "frames": frames,
            "seconds": frames / CAMERA_HZ}


def _jitter(sim: SimWorld, course: Course, rng: np.random.Generator) -> tuple[float, float, float]:
    w = sim.world
    for _ in range(100):
        x = course.start[0] + rng.normal(0.0, w.jitter_xy)
        y = course.start[1] + rng.normal(0.0, w.jitter_xy)
        yaw = course.start[2] + rng.normal(0.0, w.jitter_yaw)
        if sim.collider.obstacle_distance(x, y) >= _START_CLEARANCE:
            return x, y, yaw
    return course.start


def _drive(sim: SimWorld, expert: Expert, course: Course, start: tuple[float, float, float],
           seconds: float | None, writer: DatasetWriter, t0_ns: int) -> tuple[int, int]:
    """Record one clip; returns (frames written, clip end ns)."""
    limit = course.t_max if seconds is None else seconds
    n_frames = max(round(limit * CAMERA_HZ), 1)
    obs = sim.reset(course, start=start)
    expert.start(obs.pose)
    substeps = round(PHYSICS_HZ / CAMERA_HZ)
    gx, gy = course.goal
    _odometry(writer, t0_ns, obs)
    for i in range(n_frames):
        t_ns = t0_ns + i * _FRAME_NS
        command = expert.command(obs.pose, 1.0 / CAMERA_HZ)
        writer.add_goal(t_ns, gx, gy)
        writer.add_frame(t_ns, obs.image)
        writer.add_command(t_ns, command.forward, command.yaw)
        for j in range(substeps):
            obs = sim.step(command, 1.0 / PHYSICS_HZ)
            _odometry(writer, t_ns + (j + 1) * _PHYS_NS, obs)
        if seconds is None and obs.goal_reached:
            return i + 1, t0_ns + (i + 1) * _FRAME_NS
    return n_frames, t0_ns + n_frames * _FRAME_NS


def _odometry(writer: DatasetWriter, t_ns: int, obs) -> None:
    p: Pose = obs.pose
    writer.add_odometry(t_ns, p.x, p.y, p.yaw, obs.velocity.forward, obs.velocity.yaw)
