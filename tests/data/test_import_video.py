"""Video + command CSV import, with videos written here by OpenCV."""

from __future__ import annotations

import numpy as np
import pytest

from imitgp.data import Dataset
from imitgp.data.importers._common import ClipPlan
from imitgp.data.importers.video import import_video, read_commands_csv
from imitgp.errors import ImportSourceError
from tests.conftest import write_commands_csv, write_video


def _csv(tmp_path, seconds=3.0, rate=20.0, name="c.csv"):
    rows = [(round(i / rate, 4), 0.3, 0.2 * np.sin(i / rate)) for i in range(int(seconds * rate) + 1)]
    return write_commands_csv(tmp_path / name, rows), rows


@pytest.mark.parametrize("fourcc,suffix", [("MJPG", ".avi"), ("mp4v", ".mp4")])
def test_video_import_gives_gray_frames_commands_and_clips(tmp_path, fourcc, suffix):
    video = tmp_path / f"run{suffix}"
    write_video(video, frames=30, fps=10.0, size=(160, 120), fourcc=fourcc)
    csv, rows = _csv(tmp_path)
    out = tmp_path / "run.mcap"
    summary = import_video(video, csv, out, hfov_deg=70.0, size=(80, 40), plan=ClipPlan(seconds=1.0))
    assert (summary.frames, summary.clips) == (30, 3)
    with Dataset.open(out) as ds:
        assert [c.frames for c in ds.clips] == [10, 10, 10]
        clip = ds.clip(ds.clips[1])
        assert clip.frames.shape == (10, 40, 80)
        assert clip.camera.hfov_deg == pytest.approx(70.0)
        # frame k is at k / fps; the command is the CSV row at or before it
        np.testing.assert_array_equal(clip.stamps_ns, np.arange(10, 20) * 100_000_000)
        expected = [rows[2 * k][2] for k in range(10, 20)]
        np.testing.assert_allclose(clip.yaw_degps, np.degrees(expected), rtol=1e-9)
        np.testing.assert_allclose(clip.forward_cmps, 30.0)
        # colour became gray: the orange box is brighter than the dark background
        assert clip.frames[0].max() > 100 and clip.frames[0].min() < 60


def test_clip_ranges(tmp_path):
    video = tmp_path / "v.avi"
    write_video(video, frames=30)
    csv, _ = _csv(tmp_path)
    out = tmp_path / "v.mcap"
    import_video(video, csv, out, size=None, plan=ClipPlan(ranges=[(0.0, 0.5), (1.0, 2.5)]))
    with Dataset.open(out) as ds:
        assert [(c.name, c.frames) for c in ds.clips] == [("clip-000", 5), ("clip-001", 15)]
        assert ds.clip("clip-000").frames.shape[1:] == (120, 160)


def test_csv_with_wrong_columns(tmp_path):
    bad = write_commands_csv(tmp_path / "bad.csv", [(0, 0, 0)], header="t,v,w")
    with pytest.raises(ImportSourceError, match=r"bad.csv: line 1: .*lacks time_s, forward_mps, yaw_radps"):
        read_commands_csv(bad)


def test_csv_times_going_backwards_name_the_line(tmp_path):
    bad = write_commands_csv(tmp_path / "back.csv", [(0.0, 0, 0), (0.2, 0, 0), (0.1, 0, 0)])
    with pytest.raises(ImportSourceError, match=r"back.csv: line 4: time 0.1 s goes backwards"):
        read_commands_csv(bad)


def test_csv_with_a_bad_number(tmp_path):
    bad = tmp_path / "nan.csv"
    bad.write_text("time_s,forward_mps,yaw_radps\n0,0.3,abc\n")
    with pytest.raises(ImportSourceError, match="line 2: expected 3 numbers"):
        read_commands_csv(bad)


def test_commands_that_do_not_cover_the_video(tmp_path):
    video = tmp_path / "v.avi"
    write_video(video, frames=30)  # 3 s
    csv, _ = _csv(tmp_path, seconds=1.0)
    out = tmp_path / "v.mcap"
    with pytest.raises(ImportSourceError, match=r"commands cover 0.00-1.00 s but the frames span 0.00-2.90 s"):
        import_video(video, csv, out)
    assert not out.exists() and not list(tmp_path.glob("*.part")), "no partial output is left"


def test_video_that_cannot_be_opened(tmp_path):
    fake = tmp_path / "fake.mp4"
    fake.write_bytes(b"\x00" * 1000)
    csv, _ = _csv(tmp_path)
    with pytest.raises(ImportSourceError, match="fake.mp4: cannot be opened as a video|fake.mp4: no frame"):
        import_video(fake, csv, tmp_path / "o.mcap")
    with pytest.raises(ImportSourceError, match="no such video file"):
        import_video(tmp_path / "absent.mp4", csv, tmp_path / "o.mcap")


def test_clip_ranges_count_from_the_first_frame_even_before_the_first_command(tmp_path):
    video = tmp_path / "v.avi"
    write_video(video, frames=30)  # 0.0 .. 2.9 s
    csv = write_commands_csv(tmp_path / "late.csv", [(0.4 + i / 10, 0.3, 0.0) for i in range(26)])
    out = tmp_path / "v.mcap"
    import_video(video, csv, out, size=None, plan=ClipPlan(ranges=[(0.0, 1.0), (1.0, 2.0)]))
    with Dataset.open(out) as ds:
        # the first range starts at the first commanded frame (0.4 s), ends at 1.0 s
        assert [(c.start_ns, c.end_ns, c.frames) for c in ds.clips] == [
            (400_000_000, 1_000_000_000, 6), (1_000_000_000, 2_000_000_000, 10)]
    with pytest.raises(ImportSourceError, match="holds no commanded frame"):  # before the first command
        import_video(video, csv, tmp_path / "w.mcap", size=None, plan=ClipPlan(ranges=[(0.0, 0.3)]))
    with pytest.raises(ImportSourceError, match="ends after the recording"):
        import_video(video, csv, tmp_path / "w.mcap", size=None, plan=ClipPlan(ranges=[(2.0, 6.0)]))
