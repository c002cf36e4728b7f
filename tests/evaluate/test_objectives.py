"""Formula (3), end to end: a dataset written in SI, a constant controller, F and Y by hand."""

from __future__ import annotations

import math

import pytest

from imitgp.data import Dataset
from imitgp.evaluate.imitation import Imitation
from imitgp.evaluate.objectives import imitation_score, mean_scores
from imitgp.program.tree import Program, node
from tests.conftest import write_clips


def _by_hand(recorded: list[tuple[float, float]], forward_cmps: float, yaw_degps: float) -> tuple[float, float]:
    """sqrt(sum_i (f_Ri - f_Ai)^2) and the same for yaw, recorded SI turned to cm/s and deg/s."""
    f = math.sqrt(sum((100.0 * v - forward_cmps) ** 2 for v, _ in recorded))
    y = math.sqrt(sum((w * 180.0 / math.pi - yaw_degps) ** 2 for _, w in recorded))
    return f, y


def test_formula_3_is_the_per_clip_root_sum_of_squares_averaged_over_clips(tmp_path):
    truth = write_clips(tmp_path / "d.mcap", clips=3, frames=12)
    program = Program("command", {"command": node("directMove", node("scalarConstant", value=25.0),
                                                  node("scalarConstant", value=-3.0))})
    with Dataset.open(tmp_path / "d.mcap") as ds:
        clips = [ds.clip(name) for name in ("c0", "c1", "c2")]
    score = Imitation(clips, rotation="none")(program)
    per_clip = [_by_hand([tuple(row) for row in truth["commands"][name]], 25.0, -3.0) for name in ("c0", "c1", "c2")]
    assert score.objectives["F"] == pytest.approx(sum(f for f, _ in per_clip) / 3, rel=1e-9)
    assert score.objectives["Y"] == pytest.approx(sum(y for _, y in per_clip) / 3, rel=1e-9)
    # the RMSE beside it pools the frames: sqrt(sum of squares over all 36 frames / 36)
    assert score.details["rmse_yaw"] == pytest.approx(math.sqrt(sum(y * y for _, y in per_clip) / 36), rel=1e-9)
    assert [p["clip"] for p in score.parts] == ["c0", "c1", "c2"]


def test_a_perfect_imitation_scores_zero_and_a_failed_one_nan():
    exact = imitation_score("c", [10.0, 20.0], [1.0, -1.0], [10.0, 20.0], [1.0, -1.0])
    assert (exact.F, exact.Y) == (0.0, 0.0)
    failed = imitation_score("c", [10.0], [1.0], [math.nan], [1.0])
    assert math.isnan(failed.F) and math.isnan(mean_scores([exact, failed])["Y"])
    # longer clips weigh more in the pooled RMSE, not in F
    short = imitation_score("a", [0.0], [0.0], [3.0], [0.0])
    long = imitation_score("b", [0.0] * 4, [0.0] * 4, [0.0] * 4, [0.0] * 4)
    pooled = mean_scores([short, long])
    assert pooled["F"] == pytest.approx(1.5) and pooled["rmse_forward"] == pytest.approx(3.0 / math.sqrt(5))
