"""A dataset exported as a rosbag2 folder holds every message as it was, and the clips."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap.writer import Writer
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Reader
from ruamel.yaml import YAML

from imitgp.data import Dataset
from imitgp.data import messages as m
from imitgp.data.export_rosbag2 import CLIPS_KEY, DATASET_KEY, export_rosbag2
from imitgp.data.reader import DatasetWarning
from imitgp.errors import DatasetError
from tests.conftest import write_clips


def mcap_messages(path: Path) -> list[tuple[str, str, int, bytes]]:
    """(topic, type, log time, CDR bytes) of every message, read with the stock mcap reader."""
    with open(path, "rb") as f:
        return sorted((channel.topic, schema.name, message.log_time, bytes(message.data))
                      for schema, channel, message in make_reader(f).iter_messages())


def mcap_schemas(path: Path) -> dict[str, str]:
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    return {c.topic: summary.schemas[c.schema_id].data.decode() for c in summary.channels.values()}


def export(source: Path, target: Path, **options):
    with Dataset.open(source) as ds:
        return export_rosbag2(ds, target, **options)


@pytest.fixture
def dataset(tmp_path) -> Path:
    path = tmp_path / "d.mcap"
    write_clips(path, clips=3, frames=6, chunk_size=16 * 1024)  # several chunks
    return path


def test_every_message_keeps_its_topic_type_timestamp_and_bytes(tmp_path, dataset):
    bag = tmp_path / "bags" / "lab"
    result = export(dataset, bag)
    assert sorted(p.name for p in bag.iterdir()) == ["lab.mcap", "metadata.yaml"]
    original = mcap_messages(dataset)
    assert result.messages == len(original) == 3 * 6 * 3 + 3 + 1
    assert result.topics == {"/cmd_vel": 18, "/camera/camera_info": 1, "/camera/image_raw": 18, "/odom": 18,
                             "/goal": 3}

    with Reader(bag) as reader:
        assert reader.message_count == len(original)
        assert {c.topic: c.msgcount for c in reader.connections} == result.topics
        schemas = mcap_schemas(dataset)
        for connection in reader.connections:  # the dataset's own definitions, not regenerated ones
            assert connection.msgdef.data == schemas[connection.topic]
            assert connection.digest.startswith("RIHS01_")
        exported = sorted((c.topic, c.msgtype, t, bytes(raw)) for c, t, raw in reader.messages())
    assert exported == original

    with AnyReader([bag]) as reader:  # types come from the bag's definitions, no typestore given
        again = sorted((c.topic, c.msgtype, t, bytes(raw)) for c, t, raw in reader.messages())
        assert again == original
        image = next(c for c in reader.connections if c.topic == m.IMAGE_TOPIC)
        _, t, raw = next(reader.messages(connections=[image]))
        msg = reader.deserialize(raw, image.msgtype)
        assert (msg.encoding, msg.width, msg.height) == ("mono8", 64, 32)
        assert m.stamp_ns(msg.header.stamp) == t


def test_the_clips_are_in_custom_data(tmp_path, dataset):
    bag = tmp_path / "bag"
    assert export(dataset, bag).clips == 3
    info = YAML(typ="safe").load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["storage_identifier"] == "mcap"
    custom = info["custom_data"]
    with Dataset.open(dataset) as ds:
        expected = [{"name": c.name, "start_ns": c.start_ns, "end_ns": c.end_ns, "frames": c.frames}
                    for c in ds.clips]
    assert json.loads(custom[CLIPS_KEY]) == expected
    assert json.loads(custom[DATASET_KEY])["source"] == "test"


def test_an_existing_folder_is_refused_unless_empty_or_forced(tmp_path, dataset):
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "keep.txt").write_text("mine")
    with pytest.raises(DatasetError, match="exists already and is not empty; use --force"):
        export(dataset, bag)
    assert [p.name for p in bag.iterdir()] == ["keep.txt"]

    export(dataset, bag, force=True)
    assert sorted(p.name for p in bag.iterdir()) == ["bag.mcap", "metadata.yaml"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bag", "d.mcap"]  # no temporary folder left

    empty = tmp_path / "empty"
    empty.mkdir()
    export(dataset, empty)  # an empty folder is filled without --force
    assert (empty / "metadata.yaml").is_file()


def test_a_file_or_the_dataset_s_own_folder_is_refused(tmp_path, dataset):
    with pytest.raises(DatasetError, match="is a file, not a folder"):
        export(dataset, dataset, force=True)
    with pytest.raises(DatasetError, match="holds the dataset itself"):
        export(dataset, tmp_path, force=True)
    assert dataset.is_file()


def test_a_topic_that_is_not_a_ros2_message_fails_and_leaves_nothing(tmp_path):
    path = tmp_path / "mixed.mcap"
    with open(path, "wb") as f:
        writer = Writer(f)
        writer.start(profile="ros2")
        image = writer.register_schema(m.IMAGE, "ros2msg", m.msgdef(m.IMAGE).encode())
        notes = writer.register_schema("note", "jsonschema", b"{}")
        images = writer.register_channel(m.IMAGE_TOPIC, "cdr", image)
        texts = writer.register_channel("/notes", "json", notes)
        writer.add_message(texts, 1, b'{"a": 1}', 1)
        writer.add_message(images, 2, b"\x00\x01\x00\x00", 2)  # never decoded here
        writer.finish()
    bag = tmp_path / "out" / "bag"
    with pytest.warns(DatasetWarning), pytest.raises(DatasetError, match="'/notes' is json .* not a ROS 2 message"):
        export(path, bag)
    assert list((tmp_path / "out").iterdir()) == []
