"""Goal reaching vs contact (formula 2): by hand, through the adapter protocol, and in the built-in world."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from imitgp.data.camera import Camera
from imitgp.program.tree import Program, node
from imitgp.sim.goal import APPROACH_SPEED, GoalSpec, drive
from imitgp.sim.protocol import Command, Observation, Pose

REFERENCE = Path(__file__).resolve().parents[2] / "imitgp" / "program" / "controllers" / "reference-flow-balance.json"


class Corridor:
    """A protocol-only simulator: a robot on a line (y = 0) that moves at the commanded forward
    speed; the goal is at x = goal; an obstacle is 10 cm from the robot while 1 <= x < 1.5 m.
    Another simulator plugs in exactly like this: ``courses``, ``reset``, ``step``."""

    courses = ("line",)

    def __init__(self, goal: float = 2.0, radius: float = 0.3) -> None:
        self.goal, self.radius = goal, radius
        self.camera = Camera.from_hfov(16, 8, 90.0)

    def reset(self, course: str) -> Observation:
        self.x, self.t = 0.0, 0.0
        return self._observe()

    def step(self, command: Command, dt: float) -> Observation:
        self.x += command.forward * dt
        self.t += dt
        return self._observe()

    def _observe(self) -> Observation:
        distance = abs(self.goal - self.x)
        return Observation(self.t, self.t, Pose(self.x, 0.0, 0.0), Command(0.0, 0.0), distance * 100.0, 0.0,
                           0.10 if 1.0 <= self.x < 1.5 else 1.0, False, distance <= self.radius,
                           np.full((8, 16), 100, np.uint8))


def constant(forward_cmps: float) -> Program:
    return Program("command", {"command": node("directMove", node("scalarConstant", value=forward_cmps),
                                               node("scalarConstant", value=0.0))})


def test_formula_2_on_a_hand_checked_trajectory():
    # 20 cm/s toward a goal 2 m away, reached within 0.3 m: at x = 1.7 m, t = 8.5 s;
    # 10 cm from the obstacle for x in [1, 1.5): 2.5 s of contact
    run = drive(constant(20.0), Corridor(), "line", t_max=30.0)
    assert run.reached and run.time == pytest.approx(8.5, abs=1e-9) and run.G == run.time
    assert run.C == pytest.approx(2.5, abs=0.021)  # counted per 20 ms physics step
    assert len(run.path) == round(8.5 * 10) + 1  # one pose per camera frame, then the last


def test_formula_2_when_the_goal_is_not_reached():
    # 5 cm/s for 10 s: at x = 0.5 m, d_min = 1.5 m: G = t_max + d_min / V = 10 + 1.5 / 0.1
    run = drive(constant(5.0), Corridor(), "line", t_max=10.0)
    assert not run.reached and run.time == 10.0
    assert run.d_min == pytest.approx(1.5, abs=1e-9)
    assert run.G == pytest.approx(10.0 + 1.5 / APPROACH_SPEED, abs=1e-9) and run.C == 0.0


def test_the_program_drives_with_its_own_bounded_commands():
    fast = constant(80.0).replace(limits={"forward": (0.0, 20.0)})
    assert drive(fast, Corridor(), "line", t_max=30.0).time == pytest.approx(8.5, abs=1e-9)


def test_the_reference_controller_on_a_course_gives_the_same_scores_every_time():
    reference = Program.load(REFERENCE)
    evaluator = GoalSpec(world="bookshelves", courses=("c",), t_max=30.0).build()
    first, second = evaluator(reference), evaluator(reference)
    assert first.valid and first.objectives == second.objectives
    run = evaluator.runs(reference)[0]
    assert first.objectives["G"] == pytest.approx(run.G) and first.objectives["C"] == pytest.approx(run.C)
    # the flow-balance controller avoids walls but ignores the goal: it does not reach it in 30 s
    assert not run.reached and run.G == pytest.approx(30.0 + run.d_min / APPROACH_SPEED)
    assert 0.0 <= run.C <= 30.0 and np.isfinite(run.path).all()


def test_a_restricted_program_goes_to_the_goal_when_it_sees_no_obstacle():
    windows = ({"x1": 0.0, "x2": 0.5, "y1": 0.0, "y2": 1.0, "sign": "+", "alpha": 0.0},)
    blob = {"format": "imitgp-program", "format_version": 1, "structure": "restricted",
            "params": {"goal_speed": 40.0, "goal_gain": 2.0},
            "trees": {"detection": {"op": "scalarThreshold", "params": {"level": 1.0}, "children": [
                {"op": "windowsIntegralCompute", "params": {"alpha0": 0.0, "windows": list(windows)},
                 "children": [{"op": "videoImage"}]}]},
                "command": {"op": "directMove", "children": [{"op": "scalarConstant", "params": {"value": 0.0}},
                                                             {"op": "scalarConstant", "params": {"value": 0.0}}]}}}
    never = Program.from_json(blob)  # the detection's window integral is always 0: never an obstacle
    evaluator = GoalSpec(world="bookshelves-1", courses=("d",), t_max=30.0, size=(80, 40), hfov_deg=100.0).build()
    run = evaluator.runs(never)[0]
    # course d: 4.7 m straight down the room at 40 cm/s, nothing in the way: 11 s, no contact
    assert run.reached and run.time == pytest.approx(11.0, abs=0.5) and run.C == 0.0


def test_the_shipped_restricted_reference_detects_and_avoids_on_its_way_to_the_goal():
    # Fig. 1's flow balance as the command tree of Fig. 2's structure: an obstacle when the
    # mean flow magnitude is above 3 px per frame (at 160x80), else straight to the target
    restricted = Program.load("reference-flow-balance-restricted")
    assert restricted.structure == "restricted" and set(restricted.trees) == {"detection", "command"}
    evaluator = GoalSpec(world="bookshelves", courses=("d",), t_max=30.0, size=(160, 80), hfov_deg=100.0).build()
    run = evaluator.runs(restricted)[0]
    # measured on 2026-12-21: reached in 14.8 s with 2.1 s of contact (the free reference
    # does not reach course d in 30 s)
    assert run.reached and run.time == pytest.approx(14.8, abs=2.0) and run.C < 5.0
    free = evaluator.runs(Program.load("reference-flow-balance-free"))[0]
    assert not free.reached


def test_cli_eval_world_prints_courses_writes_json_and_a_plot(tmp_path):
    plot = tmp_path / "tracks.png"
    done = subprocess.run([sys.executable, "-m", "imitgp", "eval", REFERENCE, "--world", "bookshelves",
                           "--courses", "a,b", "--t-max", "5", "--plot", plot, "--json"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    assert [c["course"] for c in result["courses"]] == ["a", "b"] and result["world"] == "bookshelves"
    assert result["mean"]["G"] == pytest.approx(np.mean([c["G"] for c in result["courses"]]))
    import cv2

    image = cv2.imread(str(plot))
    assert image is not None and image.shape[0] > 300 and image.std() > 10
    test = subprocess.run([sys.executable, "-m", "imitgp", "eval", REFERENCE, "--world", "bookshelves",
                           "--courses", "test", "--t-max", "2"], capture_output=True, text=True, timeout=120)
    assert test.returncode == 0, test.stderr
    assert "bookshelves-test" in test.stdout and all(c in test.stdout for c in ("ta", "tb", "tc", "td"))
    wrong = subprocess.run([sys.executable, "-m", "imitgp", "eval", REFERENCE, "--world", "bookshelves",
                            "--courses", "zz"], capture_output=True, text=True, timeout=60)
    assert wrong.returncode == 2 and "no course 'zz'" in wrong.stderr and len(wrong.stderr.splitlines()) == 1


def test_cli_inspect_world_saves_a_closed_loop_recording(tmp_path):
    from rerun.chunk import RrdReader  # rerun-sdk is in the test extra

    out = tmp_path / "run.rrd"
    done = subprocess.run([sys.executable, "-m", "imitgp", "inspect", REFERENCE, "--world", "bookshelves",
                           "--course", "a", "--t-max", "3", "--save", out], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    entities = {chunk.entity_path for chunk in RrdReader(out).stream()}
    assert {"/camera/image", "/world/map", "/world/trajectory", "/world/robot"} <= entities
    assert any(e.startswith("/program/command/directMove") for e in entities)
    frames = [row for chunk in RrdReader(out).stream().filter(content="/world/robot", is_static=False)
              for row in chunk.to_record_batch().column("frame").to_pylist()]
    assert sorted(frames) == list(range(30))  # 3 s at 10 Hz
    assert math.isfinite(float(done.stderr.split("G ")[1].split(",")[0]))
