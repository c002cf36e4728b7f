"""Choosing clips: names, globs, time ranges, cutting, and the train/validation/test split."""

from __future__ import annotations

import math

import pytest

from imitgp.data import Dataset
from imitgp.data.select import matching_clips, parse_time_range, split_clips
from imitgp.errors import DatasetError
from tests.conftest import write_clips


@pytest.fixture
def dataset(tmp_path):
    # 6 clips c0..c5 of 2.5 s (25 frames at 10 Hz), 0.5 s apart: c_k starts at 3 k s
    write_clips(tmp_path / "d.mcap", clips=6, frames=25, odometry=False)
    with Dataset.open(tmp_path / "d.mcap") as ds:
        yield ds


def names(infos):
    return [c.name for c in infos]


def test_time_ranges_parse_and_bad_ones_are_refused():
    assert parse_time_range("3:7.5") == (3.0, 7.5)
    assert parse_time_range(" 39: ") == (39.0, math.inf)
    assert parse_time_range(":2") == (-math.inf, 2.0)
    assert parse_time_range("c1") is None and parse_time_range("seg-2/*") is None
    with pytest.raises(DatasetError, match="END > START"):
        parse_time_range("5:1")


def test_test_then_validation_then_train_never_overlap(dataset):
    split = split_clips(dataset, test=["c5"], validation=["c[02]"])
    assert names(split.test) == ["c5"] and names(split.validation) == ["c0", "c2"]
    assert names(split.train) == ["c1", "c3", "c4"]
    fraction = split_clips(dataset, test=["c5"], validation_fraction=0.4)
    assert names(fraction.validation) == ["c1", "c3"]  # evenly spread over the rest
    assert not set(names(fraction.validation)) & set(names(fraction.train))


def test_a_time_range_takes_the_clips_whose_middle_it_holds(dataset):
    split = split_clips(dataset, test=["8.9:"])  # c3 (9.0-11.5 s) on
    assert names(split.test) == ["c3", "c4", "c5"]
    assert names(matching_clips(dataset, ["2:6.5"])) == ["c1"]  # c1's middle is at 4.25 s


def test_cut_pieces_are_named_after_their_clip_and_chosen_by_it(dataset):
    # the bug this replaced: every recipe with clip_seconds failed with "no clip named 'c0/000'"
    split = split_clips(dataset, clips=["c[0-3]"], clip_seconds=1.0, test=["c3"], validation=["c2/001"])
    assert names(split.test) == ["c3/000", "c3/001"]  # 2.5 s: two whole pieces of 1 s
    assert names(split.validation) == ["c2/001"]
    assert names(split.train) == ["c0/000", "c0/001", "c1/000", "c1/001", "c2/000"]
    assert all(c.frames == 10 for c in split.train)
    clip = dataset.clip(split.train[1])
    assert len(clip) == 10


def test_a_pattern_that_matches_nothing_is_an_error_naming_it(dataset):
    with pytest.raises(DatasetError, match="test clip 'c9' matches no clip"):
        split_clips(dataset, test=["c9"])
    with pytest.raises(DatasetError, match="validation clip"):
        split_clips(dataset, validation=["70:80"])
    with pytest.raises(DatasetError, match="no training clip"):
        split_clips(dataset, test=["c*"])
    with pytest.raises(DatasetError, match="clip length"):
        split_clips(dataset, clip_seconds=float("nan"))
