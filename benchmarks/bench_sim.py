"""Speed of the built-in simulator (issue 5): rendered frames per second at 320x160 on
one core, and simulated seconds per wall second for a 60 s course with a trivial
controller. Not a timed test: it prints figures and their ratio to the goals.

    python benchmarks/bench_sim.py [--frames 3000] [--threads 1]
"""

from __future__ import annotations

import argparse
import math
import time

import cv2
import numpy as np

from imitgp.sim.env import SimWorld
from imitgp.sim.expert import Expert
from imitgp.sim.protocol import Command
from imitgp.sim.raycast import Renderer
from imitgp.sim.world import load_world

RENDER_GOAL_FPS = 5000.0
REALTIME_GOAL = 500.0


def _poses(world_name: str, n: int) -> list[tuple[float, float, float]]:
    """Poses along the expert's drives of every course, cycled to ``n``."""
    sim = SimWorld(world_name, camera=False)
    poses = []
    for name in sim.courses:
        course = sim.world.course(name)
        expert = Expert(sim.world, course, rng=np.random.default_rng(0), collider=sim.collider)
        obs = sim.reset(name)
        expert.start(obs.pose)
        while not obs.goal_reached and obs.t < course.t_max:
            obs = sim.step(expert.command(obs.pose, 0.1), 0.1)
            poses.append((obs.pose.x, obs.pose.y, obs.pose.yaw))
    return [poses[i % len(poses)] for i in range(n)]


def bench_render(world_name: str, frames: int) -> tuple[float, float, float]:
    """(median and 90th percentile us per frame, frames per second over the whole run)."""
    renderer = Renderer(load_world(world_name))
    poses = _poses(world_name, frames)
    for p in poses[:50]:
        renderer.render(*p)
    times = np.empty(len(poses))
    start = time.perf_counter()
    for i, p in enumerate(poses):
        t0 = time.perf_counter()
        renderer.render(*p)
        times[i] = time.perf_counter() - t0
    total = time.perf_counter() - start
    return float(np.median(times) * 1e6), float(np.percentile(times, 90) * 1e6), len(poses) / total


def bench_realtime(world_name: str, course: str, *, look: bool, seconds: float = 60.0) -> float:
    """Simulated seconds per wall second: a trivial controller stepping at 10 Hz.

    ``look``: the controller reads every camera frame (so each is rendered); else it
    never does and the lazily rendered frames cost nothing.
    """
    sim = SimWorld(world_name)
    sim.reset(course)
    start = time.perf_counter()
    obs = sim.reset(course)
    while obs.t < seconds - 1e-9:
        # trivial controller: forward, turn away when something is close
        brightness = float(obs.image[100, 160]) if look else 0.0
        yaw = 1.0 if obs.obstacle_distance_m < 0.3 else 0.1 * math.sin(obs.t) + 0.0 * brightness
        obs = sim.step(Command(0.3, yaw), 0.1)
    return seconds / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=3000)
    parser.add_argument("--threads", type=int, default=1, help="OpenCV threads (1: one core)")
    args = parser.parse_args()
    cv2.setNumThreads(args.threads)
    print(f"OpenCV {cv2.__version__}, numpy {np.__version__}, cv2 threads {args.threads}")
    for name in ("bookshelves", "corridor", "textured-blocks"):
        median_us, p90_us, fps = bench_render(name, args.frames)
        print(f"render {name:16s} 320x160: median {median_us:4.0f} us/frame (p90 {p90_us:4.0f}), "
              f"{1e6 / median_us:5.0f} frames/s at the median, {fps:5.0f} over the run "
              f"({fps / RENDER_GOAL_FPS:.2f}x the {RENDER_GOAL_FPS:.0f} goal)")
    for name, course in (("bookshelves", "a"), ("corridor", "c01")):
        for look in (True, False):
            rt = bench_realtime(name, course, look=look)
            label = "reads every frame (10 Hz)" if look else "never reads a frame      "
            print(f"sim {name:12s} 60 s, {label}: {rt:7.0f}x real time "
                  f"({rt / REALTIME_GOAL:.2f}x the {REALTIME_GOAL:.0f}x goal)")


if __name__ == "__main__":
    main()
