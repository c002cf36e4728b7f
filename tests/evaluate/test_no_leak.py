"""No leaked answer: recorded commands reach an imitation score only as its target.

A dataset without odometry de-rotates flow by a rotation estimated from the images,
the same in the batched score and in the streaming controller a robot runs; a
program built to read the de-rotation scores no better than the constant predictor.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from imitgp.data import Camera, Dataset, DatasetWriter
from imitgp.evaluate import clip_context, run_batched
from imitgp.evaluate.baselines import fit_baselines
from imitgp.evaluate.context import rotation_source, rotations
from imitgp.evaluate.imitation import Imitation
from imitgp.evaluate.fitting import FitOptions
from imitgp.evaluate.objectives import imitation_score
from imitgp.evaluate.scoring import score, score_live
from imitgp.program.grammar import load_grammar
from imitgp.program.operators import Limits, generate_program
from imitgp.program.tree import Program, node
from imitgp.kinds import Window
from imitgp.registry import FrameContext


def _steering(count: int, rng: np.random.Generator) -> np.ndarray:
    """A driver's yaw, deg/s: smooth (lag-1 autocorrelation ~0.9), like a hand on a stick."""
    yaw = np.zeros(count)
    for t in range(1, count):
        yaw[t] = 0.92 * yaw[t - 1] + rng.normal(0, 8.0)
    return yaw


def write_static_scene(path, *, clips: int = 4, frames: int = 30, seed: int = 0):
    """A camera that never moves (the same textured frame) while the recorded yaw wanders."""
    rng = np.random.default_rng(seed)
    camera = Camera.from_hfov(64, 32, 90.0)
    image = cv2.GaussianBlur(rng.uniform(0, 255, (32, 64)).astype(np.float32), (0, 0), 1.5).astype(np.uint8)
    with DatasetWriter(path, camera=camera, source="test: a static camera") as writer:
        t = 0
        for c in range(clips):
            start = t
            for yaw in _steering(frames, rng):
                writer.add_command(t, 0.3, math.radians(yaw))
                writer.add_frame(t, image)
                t += 100_000_000
            writer.add_clip(f"s{c}", start, t)
            t += 500_000_000
    return path


def copy_the_rotation() -> Program:
    """Flow of the camera image, its horizontal component averaged over the whole image: a
    program whose yaw is whatever rotation the flow was de-rotated by."""
    whole = (Window(0.0, 0.5, 0.0, 1.0, "+", 1.0),)
    flow = node("horizontalProjection", node("lucasKanade", node("videoImage"), window=7))
    return Program("command", {"command": node("directMove", node("scalarConstant", value=30.0),
                                               node("windowsIntegralCompute", flow, alpha0=0.0, windows=whole))})


def test_a_program_copying_the_previous_command_learns_nothing(tmp_path):
    path = write_static_scene(tmp_path / "static.mcap")
    with Dataset.open(path) as ds:
        clips = [ds.clip(c) for c in ds.clips]
    assert rotation_source(clips[0]) == "visual"  # no odometry: the images' own rotation
    fit = FitOptions(coefficients=True, scaling=True, folds=0)
    fitted = Imitation(clips, fit=fit)(copy_the_rotation(), fit=True)
    constant = fit_baselines(clips).scores(clips)["constant"]
    assert fitted.valid and fitted.objectives["Y"] >= 0.98 * constant["Y"], (fitted.objectives["Y"], constant["Y"])

    # the same program, de-rotated by the recorded previous command as before: it copies it
    scores = []
    for clip in clips:
        ctx = clip_context(clip)
        leaked = np.zeros(len(clip))
        leaked[1:] = np.radians(clip.yaw_degps[:-1]) * clip.dt_s[1:]
        ctx = FrameContext(ctx.image, ctx.dt, leaked, ctx.target_distance, ctx.target_direction,
                           ctx.camera_k, None, ctx.size)
        result = run_batched(copy_the_rotation(), ctx)
        slope = np.polyfit(result.yaw, clip.yaw_degps, 1)
        scores.append(imitation_score(clip.name, clip.forward_cmps, clip.yaw_degps, result.forward,
                                      np.polyval(slope, result.yaw)).Y)
    assert np.mean(scores) < 0.6 * constant["Y"]  # what a leak would have scored


def _moving_clips(tmp_path, odometry: bool):
    from tests.conftest import write_clips

    write_clips(tmp_path / "moving.mcap", clips=2, frames=8, width=48, height=24, odometry=odometry)
    with Dataset.open(tmp_path / "moving.mcap") as ds:
        return [ds.clip(c) for c in ds.clips]


@pytest.mark.parametrize("odometry", [True, False])
def test_batched_scores_equal_the_streaming_controllers_for_random_programs(tmp_path, odometry):
    clips = _moving_clips(tmp_path, odometry)
    assert rotation_source(clips[0]) == ("odometry" if odometry else "visual")
    grammar = load_grammar("command")
    rng = np.random.default_rng(4)
    compared = 0
    for _ in range(40):
        program = generate_program("command", {"command": grammar}, rng, limits=Limits(6, 20))
        program = program.replace(limits={"forward": (-100.0, 100.0), "yaw": (-180.0, 180.0)})
        batched = score(program, clips)
        if not batched.valid:
            continue
        live, faults = score_live(program, clips)
        assert faults == 0
        assert live.objectives["Y"] == pytest.approx(batched.objectives["Y"], rel=1e-6, abs=1e-6)
        assert live.objectives["F"] == pytest.approx(batched.objectives["F"], rel=1e-6, abs=1e-6)
        compared += 1
    assert compared >= 20


def test_fitted_programs_run_the_same_live(tmp_path):
    clips = _moving_clips(tmp_path, odometry=False)
    grammar = load_grammar("command")
    rng = np.random.default_rng(9)
    fitness = Imitation(clips, fit=FitOptions(coefficients=True, scaling=True, folds=0),
                               limits={"forward": (-50.0, 50.0), "yaw": (-30.0, 30.0)})
    compared = 0
    for _ in range(30):
        evaluation = fitness(generate_program("command", {"command": grammar}, rng, limits=Limits(6, 20)), fit=True)
        if not evaluation.valid:
            continue
        fitted = Program.from_json(evaluation.program)
        assert fitted.limits == {"forward": (-50.0, 50.0), "yaw": (-30.0, 30.0)}
        live, _ = score_live(fitted, clips)
        assert live.objectives["Y"] == pytest.approx(evaluation.objectives["Y"], rel=1e-6, abs=1e-6)
        compared += 1
    assert compared >= 15


def test_odometry_asked_of_a_clip_without_it_is_a_clear_error(tmp_path):
    from imitgp.errors import EvaluationError

    clips = _moving_clips(tmp_path, odometry=False)
    with pytest.raises(EvaluationError, match="no odometry"):
        rotations(clips[0], "odometry")
    assert np.all(rotations(clips[0], "none") == 0)
