"""What a closed-loop (goal reaching) evaluation costs, per frame: rendering vs the program.

Drives programs through the adapter protocol as the goal evaluation does
(:func:`imitgp.sim.goal.drive`: 10 Hz camera, 50 Hz physics), on one core, and splits
the wall time of each camera frame into rendering (the ray-cast renderer), the
program (the streaming controller's step) and the rest (physics, observations).
Prints simulated seconds per wall second (real-time factor) per program.

    python benchmarks/bench_closed_loop.py                       # shipped programs
    python benchmarks/bench_closed_loop.py runs/x/best.json ...  # yours too
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import cv2

from imitgp.evaluate.streaming import Controller
from imitgp.program.tree import Program
from imitgp.sim.env import SimWorld
from imitgp.sim.goal import drive

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ["reference-flow-balance", "corridor-evolved"]  # shipped controllers (imitgp/program/controllers)


class _Timed:
    """Wraps a callable and adds its wall time to a counter."""

    def __init__(self, fn) -> None:
        self.fn, self.seconds, self.calls = fn, 0.0, 0

    def __call__(self, *args, **kwargs):
        started = time.perf_counter()
        try:
            return self.fn(*args, **kwargs)
        finally:
            self.seconds += time.perf_counter() - started
            self.calls += 1


def measure(program: Program, world: str, courses: tuple[str, ...], size: tuple[int, int], t_max: float) -> dict:
    sim = SimWorld(world, size=size, hfov_deg=100.0)
    render = _Timed(sim.renderer.render)
    sim.renderer.render = render  # the frames are rendered when the controller reads them
    controller = Controller(program, sim.camera, rotation="none")
    step = _Timed(controller.step)
    controller.step = step
    simulated, started = 0.0, time.perf_counter()
    for course in courses:
        run = drive(program, sim, course, t_max=t_max, controller=controller)
        simulated += run.time
    wall = time.perf_counter() - started
    frames = step.calls
    return {"frames": frames, "simulated_s": simulated, "wall_s": wall, "realtime": simulated / wall,
            "render_ms": 1e3 * render.seconds / max(render.calls, 1),
            "program_ms": 1e3 * step.seconds / max(frames, 1),
            "other_ms": 1e3 * (wall - step.seconds - render.seconds) / max(frames, 1)}


def main(argv: list[str]) -> None:
    cv2.setNumThreads(1)  # one core, as one evaluation in a worker
    from imitgp.program import shipped

    paths = list(argv) or [name for name in SHIPPED if shipped.controller(name) is not None]
    print("closed loop on one core: bookshelves courses a-d, 20 s each at most (10 Hz camera, 50 Hz physics)")
    print(f"{'program':<34} {'camera':>8} {'frames':>7} {'render ms':>10} {'program ms':>11} {'other ms':>9} "
          f"{'sim s / wall s':>15}")
    for path in paths:
        program = Program.load(path)
        camera = program.camera or {}
        sizes = {(int(camera.get("width", 320)), int(camera.get("height", 160))), (320, 160), (160, 80)}
        for size in sorted(sizes, reverse=True):
            r = measure(program, "bookshelves", ("a", "b", "c", "d"), size, 20.0)
            print(f"{Path(path).stem:<34} {size[0]:>4}x{size[1]:<3} {r['frames']:>7} {r['render_ms']:>10.3f} "
                  f"{r['program_ms']:>11.3f} {r['other_ms']:>9.3f} {r['realtime']:>14.0f}x")


if __name__ == "__main__":
    main(sys.argv[1:])
