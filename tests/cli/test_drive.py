"""``imitgp drive``: the streaming controller on a video, through the CLI."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from tests.cli.test_cli import assert_user_error, imitgp
from tests.conftest import write_video

REFERENCE = Path(__file__).resolve().parents[2] / "imitgp" / "program" / "controllers" / "reference-flow-balance.json"


def test_drive_a_video_writes_commands_in_the_import_format(tmp_path):
    video = tmp_path / "v.avi"
    write_video(video, frames=12, fps=10.0, size=(160, 120))
    out = tmp_path / "cmd.csv"
    result = imitgp("drive", REFERENCE, "--video", video, "--commands-out", out)
    assert result.returncode == 0, result.stderr
    assert "drove 12 frames" in result.stderr and "0 faults" in result.stderr
    rows = list(csv.DictReader(out.open()))
    assert len(rows) == 12
    times = [float(r["time_s"]) for r in rows]
    np.testing.assert_allclose(times, np.arange(12) / 10.0)
    np.testing.assert_allclose([float(r["forward_mps"]) for r in rows], 0.30)  # 30 cm/s constant
    yaw = np.array([float(r["yaw_radps"]) for r in rows])
    assert np.isfinite(yaw).all() and yaw[0] == 0.0  # no motion before the second frame
    assert np.abs(yaw[1:]).max() > 0  # the moving box makes flow on one side


def test_drive_to_stdout_and_bad_inputs(tmp_path):
    video = tmp_path / "v.avi"
    write_video(video, frames=3)
    result = imitgp("drive", REFERENCE, "--video", video)
    assert result.returncode == 0 and result.stdout.startswith("time_s,forward_mps,yaw_radps")
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "imitgp-program", "format_version": 1, "structure": "command", '
                   '"trees": {"command": {"op": "directMove", "children": [{"op": "scalarConstant", '
                   '"params": {"value": 1}}, {"op": "gaussian", "params": {"sigma": 99}, '
                   '"children": [{"op": "videoImage"}]}]}}}')
    assert_user_error(imitgp("drive", bad, "--video", video), "bad.json", "gaussian")
    assert_user_error(imitgp("drive", REFERENCE, "--video", tmp_path / "none.mp4"), "no such video")


def test_primitives_and_show_commands():
    import json

    listing = json.loads(imitgp("primitives", "--json").stdout)
    names = {p["name"] for p in listing}
    assert {"gaussian", "hornSchunck", "windowsIntegralCompute", "directMove", "dilation"} <= names
    gaussian = next(p for p in listing if p["name"] == "gaussian")
    assert gaussian["params"]["sigma"] == "Normal(3, 2) in [0.0001, 20] px"
    paper = json.loads(imitgp("primitives", "--json", "--paper-only").stdout)
    assert "dilation" not in {p["name"] for p in paper}
    shown = imitgp("show", REFERENCE)
    assert shown.returncode == 0 and "hornSchunck  alpha2=2" in shown.stdout and "size 8 nodes" in shown.stdout


def test_drive_clips_commands_to_the_programs_limits(tmp_path):
    import json

    video = tmp_path / "v.avi"
    write_video(video, frames=6, fps=10.0, size=(160, 120))
    program = json.loads(REFERENCE.read_text())
    # a protected division that explodes: 1 / (window mean - itself), 1 where tiny, huge elsewhere
    window = {"op": "windowsIntegralCompute", "params": {"alpha0": 0.0, "windows": [
        {"x1": 0.0, "x2": 0.5, "y1": 0.0, "y2": 1.0, "sign": "-", "alpha": 1.0}]},
              "children": [{"op": "videoImage"}]}
    explode = {"op": "divide", "children": [{"op": "scalarConstant", "params": {"value": 1e6}}, window]}
    program["trees"]["command"]["children"][1] = explode
    program["limits"] = {"yaw": [-45.0, 45.0], "forward": [0.0, 20.0]}
    path = tmp_path / "wild.json"
    path.write_text(json.dumps(program))
    out = tmp_path / "cmd.csv"
    result = imitgp("drive", path, "--video", video, "--commands-out", out)
    assert result.returncode == 0, result.stderr
    rows = list(csv.DictReader(out.open()))
    yaw = np.degrees([float(r["yaw_radps"]) for r in rows])
    forward = np.array([float(r["forward_mps"]) for r in rows])
    assert np.abs(yaw).max() <= 45.0 + 1e-9 and np.isclose(np.abs(yaw).max(), 45.0)
    np.testing.assert_allclose(forward, 0.20)  # 30 cm/s asked, 20 allowed
