"""The command line as a user runs it: a real process, real files, exit codes, stderr."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from imitgp import __version__
from imitgp.data import Dataset
from tests.conftest import write_clips, write_commands_csv, write_video


def imitgp(*args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "imitgp", *map(str, args)], capture_output=True,
                          text=True, cwd=cwd, timeout=120)


def assert_user_error(result: subprocess.CompletedProcess, *needles: str) -> None:
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("imitgp: error: "), result.stderr
    assert "Traceback" not in result.stderr
    for needle in needles:
        assert needle in lines[0]


def test_version_and_help():
    assert imitgp("--version").stdout.strip() == f"imitgp {__version__}"
    for command in ([], ["record"], ["datasets"], ["datasets", "info"], ["datasets", "export"]):
        result = imitgp(*command, "--help")
        assert result.returncode == 0, result.stderr
        assert "Usage" in result.stdout


def test_help_does_not_import_heavy_libraries():
    code = ("import sys, imitgp.cli.main; "
            "print(sorted(m for m in ('cv2', 'numpy', 'mcap', 'rerun', 'scipy', 'rosbags') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_record_video_then_info_and_export(tmp_path):
    video = tmp_path / "run.avi"
    write_video(video, frames=40, fps=10.0)
    csv = write_commands_csv(tmp_path / "run.csv", [(i / 10, 0.3, 0.1) for i in range(41)])
    out = tmp_path / "run.mcap"
    result = imitgp("record", "--from-video", video, "--commands", csv, "--clip-seconds", "2",
                    "--hfov", "80", "-o", out)
    assert result.returncode == 0, result.stderr
    assert "wrote" in result.stderr and "2 clips" in result.stderr

    result = imitgp("datasets", "info", out, "--json")
    assert result.returncode == 0, result.stderr
    info = json.loads(result.stdout)
    assert info["frames"] == 40 and info["resolution"] == [320, 160]
    assert info["frame_rate_hz"] == pytest.approx(10.0)
    assert info["camera"]["hfov_deg"] == pytest.approx(80.0)
    assert [c["frames"] for c in info["clips"]] == [20, 20]
    assert info["commands"]["forward_cmps"] == pytest.approx([30.0, 30.0])
    topics = {t["topic"]: t["messages"] for t in info["topics"]}
    assert topics["/camera/image_raw"] == 40 and topics["/cmd_vel"] == 41

    table = imitgp("datasets", "info", out)
    assert table.returncode == 0 and "clip-001" in table.stdout and "10.00 Hz" in table.stdout

    # export a clip and import it back: the same commands
    result = imitgp("datasets", "export", out, "--clip", "clip-001", "--video", tmp_path / "c.mkv",
                    "--csv", tmp_path / "c.csv")
    assert result.returncode == 0, result.stderr
    again = tmp_path / "again.mcap"
    assert imitgp("record", "--from-video", tmp_path / "c.mkv", "--commands", tmp_path / "c.csv",
                  "-o", again).returncode == 0
    with Dataset.open(out) as a, Dataset.open(again) as b:
        first, second = a.clip("clip-001"), b.clip("clip-000")
        np.testing.assert_allclose(second.yaw_degps, first.yaw_degps)
        np.testing.assert_array_equal(second.frames, first.frames)  # FFV1 is lossless


def test_refuses_to_overwrite_without_force(tmp_path):
    out = tmp_path / "d.mcap"
    write_clips(out, clips=1, frames=2)
    video = tmp_path / "v.avi"
    write_video(video, frames=5)
    csv = write_commands_csv(tmp_path / "c.csv", [(0, 0.1, 0), (0.5, 0.1, 0)])
    assert_user_error(imitgp("record", "--from-video", video, "--commands", csv, "-o", out),
                      "exists already", "--force")
    assert imitgp("record", "--from-video", video, "--commands", csv, "-o", out, "--force").returncode == 0


@pytest.mark.parametrize("content,needle", [
    (None, "no such file"),
    (b"", "empty"),
    (b"not an mcap at all", "not an MCAP file"),
])
def test_info_on_bad_files(tmp_path, content, needle):
    path = tmp_path / "bad.mcap"
    if content is not None:
        path.write_bytes(content)
    assert_user_error(imitgp("datasets", "info", path), str(path), needle)


def test_info_on_a_truncated_file_warns_and_shows_what_is_kept(tmp_path):
    path = tmp_path / "d.mcap"
    write_clips(path, clips=5, frames=20, chunk_size=32 * 1024)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    result = imitgp("datasets", "info", cut, "--json")
    assert result.returncode == 0, result.stderr
    assert "imitgp: warning:" in result.stderr and "cut short" in result.stderr
    info = json.loads(result.stdout)
    assert info["recovered"] and 1 <= len(info["clips"]) < 5


def test_unknown_clip_name(tmp_path):
    path = tmp_path / "d.mcap"
    write_clips(path, clips=2, frames=3)
    assert_user_error(imitgp("datasets", "export", path, "--clip", "nope", "--csv", tmp_path / "x.csv"),
                      "no clip named 'nope'", "c0, c1")


def test_record_source_mistakes(tmp_path):
    out = tmp_path / "o.mcap"
    assert_user_error(imitgp("record", "-o", out), "exactly one source")
    assert_user_error(imitgp("record", "--from-bag", "a", "--from-tub", "b", "-o", out), "--from-bag, --from-tub")
    video = tmp_path / "v.avi"
    write_video(video, frames=5)
    assert_user_error(imitgp("record", "--from-video", video, "-o", out), "needs --commands")
    bad_csv = write_commands_csv(tmp_path / "bad.csv", [(0, 0, 0)], header="a,b,c")
    assert_user_error(imitgp("record", "--from-video", video, "--commands", bad_csv, "-o", out),
                      "bad.csv", "lacks")
    fake = tmp_path / "fake.mp4"
    fake.write_text("no video here")
    good_csv = write_commands_csv(tmp_path / "good.csv", [(0, 0, 0), (1, 0, 0)])
    assert_user_error(imitgp("record", "--from-video", fake, "--commands", good_csv, "-o", out), "fake.mp4")
    assert_user_error(imitgp("record", "--from-video", video, "--commands", good_csv, "--size", "big",
                             "-o", out), "WIDTHxHEIGHT")
    assert not out.exists()


def test_bad_option_is_a_usage_error():
    result = imitgp("datasets", "info", "--no-such-option")
    assert result.returncode == 2
    assert "Traceback" not in result.stderr


def test_record_real_donkeycar_tub_through_the_cli(tmp_path):
    from tests.conftest import shared_data

    tub = shared_data("donkey_tub")
    out = tmp_path / "tub.mcap"
    result = imitgp("record", "--from-tub", tub, "--max-yaw-deg", "60", "--clip-seconds", "5", "-o", out)
    assert result.returncode == 0, result.stderr
    info = json.loads(imitgp("datasets", "info", out, "--json").stdout)
    assert info["frames"] == 1078 and info["resolution"] == [160, 120]
    assert info["frame_rate_hz"] == pytest.approx(20.0, rel=0.1)
    assert all(c["duration_s"] == pytest.approx(5.0) for c in info["clips"])
    # throttle 0.25 at the default 1 m/s full throttle; steering within +-60 deg/s
    assert info["commands"]["forward_mps"] == pytest.approx([0.25, 0.25])
    assert -60.0 <= info["commands"]["yaw_degps"][0] < 0 < info["commands"]["yaw_degps"][1] <= 60.0


def test_record_real_ros1_bags_through_the_cli(tmp_path):
    from tests.conftest import shared_data

    aruco = shared_data("ros1", "aruco_images.bag")
    out = tmp_path / "aruco.mcap"
    assert_user_error(imitgp("record", "--from-bag", aruco, "-o", out), "aruco_images.bag", "--no-commands")
    result = imitgp("record", "--from-bag", aruco, "--no-commands", "-o", out)
    assert result.returncode == 0, result.stderr
    info = json.loads(imitgp("datasets", "info", out, "--json").stdout)
    assert info["frames"] >= 1 and info["resolution"] == [320, 160]
    assert info["commands"] is None
    turtles = shared_data("ros1", "turtlesim_teleop.bag")
    assert_user_error(imitgp("record", "--from-bag", turtles, "-o", tmp_path / "t.mcap"), "turtlesim_teleop.bag")


def test_the_donkeycar_workflow_on_the_real_tub(tmp_path):
    """README "Your own robot", end to end on the shared tub with a tiny budget."""
    from tests.conftest import shared_data

    tub = shared_data("donkey_tub")
    dataset = tmp_path / "donkey-tub.mcap"
    assert imitgp("record", "--from-tub", tub, "-o", dataset).returncode == 0
    shown = imitgp("datasets", "info", dataset)
    assert "seg-000" in shown.stdout and "max_yaw_deg 90.0" in shown.stdout
    recipe = (Path(__file__).resolve().parents[2] / "recipes" / "donkeycar.toml").read_text()
    recipe = recipe.replace('"../datasets/donkey-tub.mcap"', f'"{dataset}"')
    (tmp_path / "donkeycar.toml").write_text(recipe)
    run = tmp_path / "run"
    done = imitgp("evolve", tmp_path / "donkeycar.toml", "--out", run, "--set", "evolution.islands=1",
                  "--set", "evolution.population=6", "--set", "evolution.generations=1")
    assert done.returncode == 0, done.stderr
    assert "test" in done.stderr and "ridge" in done.stderr
    info = json.loads((run / "run.json").read_text())
    assert info["rotation"] == "visual" and info["test_clips"][0].startswith("seg-000/")
    scored = imitgp("eval", run / "best.json", "--live", "--json")
    assert scored.returncode == 0, scored.stderr
    result = json.loads(scored.stdout)
    assert result["interpreter"] == "streaming" and result["faults"] == 0
    best = json.loads((run / "best.json").read_text())
    assert result["sets"]["test"]["Y"] == pytest.approx(best["objectives"]["test"]["Y"], rel=1e-6)
    assert abs(np.asarray(best["limits"]["yaw"])).max() == 90.0
