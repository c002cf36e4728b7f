"""record_demonstrations writes a dataset the foundation's reader reads, reproducibly."""

from __future__ import annotations

import numpy as np
import pytest

from imitgp.data.reader import Dataset
from imitgp.errors import WorldError
from imitgp.sim.demos import record_demonstrations


def test_recorded_corridor_clips_read_back(tmp_path):
    path = tmp_path / "c.mcap"
    calls = []
    summary = record_demonstrations("corridor", path, courses=["c01", "c02"], clips=3, seconds=1.0,
                                    size=(64, 32), progress=lambda d, t: calls.append((d, t)))
    assert summary["clips"] == 3 and summary["frames"] == 30
    assert calls[-1] == (3, 3)
    ds = Dataset.open(path)
    assert [c.name for c in ds.clips] == ["000-c01", "001-c02", "002-c01"]
    clip = ds.clip(ds.clips[0].name)
    assert clip.frames.shape == (10, 32, 64) and clip.frames.dtype == np.uint8
    assert np.allclose(clip.forward_cmps, 30.0, atol=6.0)      # about 30 cm/s (sec. 6.1)
    assert clip.yaw_degps[3:].mean() < 0                       # turning right, away from the left wall
    assert clip.pose is not None and clip.goal is not None
    np.testing.assert_allclose(clip.pose[0], [1.5, 0.2, np.radians(30)], atol=1e-9)
    distance, _ = clip.target()
    assert distance[0] > 1000.0                                # cm
    jittered = ds.clip(ds.clips[2].name)
    assert not np.allclose(jittered.pose[0], clip.pose[0])


def test_same_seed_same_file_other_seed_other_file(tmp_path):
    def record(name, seed):
        path = tmp_path / name
        record_demonstrations("bookshelves-1", path, clips=2, seconds=0.5, seed=seed, size=(48, 24))
        return path.read_bytes()
    assert record("a.mcap", 4) == record("b.mcap", 4)
    assert record("a.mcap", 4) != record("c.mcap", 5)


def test_full_course_stops_at_the_goal(tmp_path):
    path = tmp_path / "full.mcap"
    summary = record_demonstrations("bookshelves-1", path, courses=["d"], size=(32, 16))
    assert 50 < summary["frames"] < 600
    clip = Dataset.open(path).clip("000-d")
    distance, _ = clip.target()
    assert distance[-1] < 40.0


def test_bad_arguments(tmp_path):
    with pytest.raises(WorldError, match="no course 'zz'"):
        record_demonstrations("corridor", tmp_path / "x.mcap", courses=["zz"])
    with pytest.raises(WorldError, match="clips"):
        record_demonstrations("corridor", tmp_path / "x.mcap", clips=0)


def test_shipped_corridor_dataset_is_reproduced_bit_for_bit(tmp_path):
    from pathlib import Path

    shipped = Path(__file__).resolve().parents[2] / "datasets" / "corridor-sim.mcap"
    again = tmp_path / "corridor-sim.mcap"
    # the command in datasets/README.md
    record_demonstrations("corridor", again, clips=20, seconds=2.5, seed=0)
    assert again.read_bytes() == shipped.read_bytes()
