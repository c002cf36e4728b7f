"""``imitgp datasets export --rosbag2``: a ROS 2 bag folder from the command line."""

from __future__ import annotations

from rosbags.highlevel import AnyReader

from tests.cli.test_cli import assert_user_error, imitgp
from tests.conftest import write_clips


def test_export_a_rosbag2_folder_then_refuse_to_overwrite_it_without_force(tmp_path):
    dataset = tmp_path / "d.mcap"
    write_clips(dataset, clips=2, frames=3)
    bag = tmp_path / "bag"
    result = imitgp("datasets", "export", dataset, "--rosbag2", bag)
    assert result.returncode == 0, result.stderr
    assert f"wrote {bag}: 21 messages on 5 topics, 2 clips" in result.stderr
    with AnyReader([bag]) as reader:
        assert {c.topic: c.msgcount for c in reader.connections}["/camera/image_raw"] == 6

    assert_user_error(imitgp("datasets", "export", dataset, "--rosbag2", bag), str(bag),
                      "exists already and is not empty", "--force")
    result = imitgp("datasets", "export", dataset, "--rosbag2", bag, "--force")
    assert result.returncode == 0, result.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bag", "d.mcap"]


def test_export_option_mistakes_are_one_line_errors(tmp_path):
    dataset = tmp_path / "d.mcap"
    write_clips(dataset, clips=1, frames=2)
    assert_user_error(imitgp("datasets", "export", dataset), "--video", "--rosbag2")
    assert_user_error(imitgp("datasets", "export", dataset, "--csv", tmp_path / "c.csv"), "give --clip")
    assert_user_error(imitgp("datasets", "export", dataset, "--clip", "c0", "--rosbag2", tmp_path / "b"),
                      "--rosbag2 exports every clip")
    assert_user_error(imitgp("datasets", "export", tmp_path / "none.mcap", "--rosbag2", tmp_path / "b"),
                      "no such file")
    assert not (tmp_path / "b").exists()
