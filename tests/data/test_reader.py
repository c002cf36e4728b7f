"""The dataset format and the indexed clip reader, on real MCAP files written here."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from imitgp.data import Camera, Dataset, DatasetWriter
from imitgp.data.reader import DatasetWarning
from imitgp.errors import DatasetError
from tests.conftest import write_clips


def test_round_trip_frames_are_byte_exact_and_commands_equal(tmp_path):
    path = tmp_path / "d.mcap"
    truth = write_clips(path)
    with Dataset.open(path) as ds:
        assert [c.name for c in ds.clips] == ["c0", "c1", "c2"]
        assert [c.frames for c in ds.clips] == [25, 25, 25]
        assert ds.format_version == 1
        for name in ("c0", "c2"):
            clip = ds.clip(name)
            assert clip.frames.dtype == np.uint8
            np.testing.assert_array_equal(clip.frames, truth["frames"][name])
            np.testing.assert_array_equal(clip.stamps_ns, truth["stamps"][name])
            # SI in the file, cm/s and deg/s in memory
            np.testing.assert_allclose(clip.forward_cmps, truth["commands"][name][:, 0] * 100.0)
            np.testing.assert_allclose(clip.yaw_degps, np.degrees(truth["commands"][name][:, 1]))
            np.testing.assert_allclose(clip.pose, truth["poses"][name], atol=1e-12)
            assert clip.camera == truth["camera"]


def test_png_compressed_images_round_trip_exactly(tmp_path):
    path = tmp_path / "png.mcap"
    truth = write_clips(path, clips=1, frames=5, image_format="png")
    with Dataset.open(path) as ds:
        assert ds.image_topic == "/camera/image_raw/compressed"
        np.testing.assert_array_equal(ds.clip("c0").frames, truth["frames"]["c0"])


def test_stock_mcap_reader_lists_channels_and_decodes_messages(tmp_path):
    path = tmp_path / "d.mcap"
    write_clips(path, clips=1, frames=3)
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        topics = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        assert topics == {
            "/camera/camera_info": "sensor_msgs/msg/CameraInfo",
            "/camera/image_raw": "sensor_msgs/msg/Image",
            "/cmd_vel": "geometry_msgs/msg/Twist",
            "/odom": "nav_msgs/msg/Odometry",
            "/goal": "geometry_msgs/msg/PointStamped",
        }
        assert all(c.message_encoding == "cdr" for c in summary.channels.values())
        decoded = {}
        for _, channel, _, msg in reader.iter_decoded_messages():
            decoded.setdefault(channel.topic, msg)
        assert decoded["/camera/image_raw"].encoding == "mono8"
        assert decoded["/cmd_vel"].linear.x == pytest.approx(0.3)
        assert decoded["/camera/camera_info"].width == 64


def test_commands_are_the_last_at_or_before_each_frame(tmp_path):
    path = tmp_path / "a.mcap"
    camera = Camera.from_hfov(8, 4, 90)
    with DatasetWriter(path, camera=camera, source="t") as w:
        w.add_frame(1_000, np.zeros((4, 8), np.uint8))  # before any command -> zero
        w.add_command(1_500, 0.1, 0.0)
        w.add_command(2_000, 0.2, 0.5)  # exactly at frame 2 -> used
        w.add_frame(2_000, np.ones((4, 8), np.uint8))
        w.add_command(2_500, 0.3, 0.0)
        w.add_command(2_900, 0.4, -0.5)
        w.add_frame(3_000, np.ones((4, 8), np.uint8))
        w.add_clip("x", 0, 4_000)
    with Dataset.open(path) as ds:
        clip = ds.clip("x")
    np.testing.assert_allclose(clip.forward_cmps, [0.0, 20.0, 40.0])
    np.testing.assert_allclose(clip.yaw_degps, [0.0, np.degrees(0.5), np.degrees(-0.5)])


def test_clip_looks_back_for_the_command_given_before_it_starts(tmp_path):
    path = tmp_path / "b.mcap"
    camera = Camera.from_hfov(8, 4, 90)
    with DatasetWriter(path, camera=camera, source="t", chunk_size=256) as w:
        w.add_command(0, 0.25, 0.1)  # the only command, long before the clip
        for i in range(50):
            w.add_frame(1_000_000_000 + i * 100_000_000, np.full((4, 8), i, np.uint8))
        w.add_clip("late", 4_000_000_000, 5_000_000_000)
    with Dataset.open(path) as ds:
        clip = ds.clip("late")
    assert len(clip) == 10
    np.testing.assert_allclose(clip.forward_cmps, 25.0)
    np.testing.assert_allclose(clip.yaw_degps, np.degrees(0.1))


def test_clip_reads_only_its_chunks(tmp_path):
    path = tmp_path / "long.mcap"
    truth = write_clips(path, clips=60, frames=25, width=64, height=48, chunk_size=64 * 1024)
    size = path.stat().st_size
    with Dataset.open(path) as ds:
        opened = ds.bytes_read
        assert opened < 0.05 * size, "open must read the summary and index only"
        assert ds.chunk_count > 60
        clip = ds.clip("c30")
        used = ds.bytes_read - opened
        np.testing.assert_array_equal(clip.frames, truth["frames"]["c30"])
        info = ds.clips[30]
        assert ds.chunks_overlapping(info.start_ns, info.end_ns) <= 3
    # one clip of sixty: a few chunks, far from a full scan
    assert used < 0.05 * size


def test_truncated_file_keeps_complete_clips_and_warns(tmp_path):
    path = tmp_path / "full.mcap"
    truth = write_clips(path, clips=6, frames=20, chunk_size=32 * 1024)
    data = path.read_bytes()
    lost_reported = 0
    for fraction in (0.35, 0.5, 0.6, 0.75, 0.9):
        cut = tmp_path / f"cut{fraction}.mcap"
        cut.write_bytes(data[: int(len(data) * fraction)])
        with pytest.warns(DatasetWarning) as caught:
            ds = Dataset.open(cut)
        assert any("cut short" in str(w.message) for w in caught)
        with ds:
            assert ds.recovered
            kept = [c.name for c in ds.clips]
            assert 1 <= len(kept) < 6
            assert kept == [f"c{i}" for i in range(len(kept))]
            lost_reported += any("clips lost" in w for w in ds.warnings)
            for name in kept:
                np.testing.assert_array_equal(ds.clip(name).frames, truth["frames"][name])
    # a clip whose record was written but whose last chunk was cut off is named as lost
    assert lost_reported >= 1


def test_plain_ros2_file_without_clip_records_is_one_clip_and_can_be_cut(tmp_path):
    from mcap_ros2.writer import Writer

    from imitgp.data import messages as m

    path = tmp_path / "plain.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        image = w.register_msgdef(m.IMAGE, m.msgdef(m.IMAGE))
        twist = w.register_msgdef(m.TWIST, m.msgdef(m.TWIST))
        for i in range(40):  # 4 s at 10 Hz, on non-standard topics
            t = 5_000_000_000 + i * 100_000_000
            w.write_message("/robot/cmd", twist, {"linear": {"x": 0.5, "y": 0, "z": 0},
                                                  "angular": {"x": 0, "y": 0, "z": 0.0}}, log_time=t)
            w.write_message("/cam/img", image, {
                "header": m.header(t, "cam"), "height": 2, "width": 3, "encoding": "rgb8",
                "is_bigendian": 0, "step": 9, "data": bytes([i] * 18)}, log_time=t)
        w.finish()
    with pytest.warns(DatasetWarning, match="CameraInfo"), Dataset.open(path) as ds:
        assert ds.format_version is None
        assert (ds.image_topic, ds.cmd_topic) == ("/cam/img", "/robot/cmd")
        assert [(c.name, c.frames) for c in ds.clips] == [("all", 40)]
        pieces = ds.cut(seconds=1.5)
        assert [(p.name, p.frames) for p in pieces] == [("all/000", 15), ("all/001", 15)]
        ranges = ds.cut(ranges=[(0.0, 1.0), (2.0, 2.5)])
        assert [p.frames for p in ranges] == [10, 5]
        clip = ds.clip(pieces[1])
        assert clip.frames.shape == (15, 2, 3)
        assert clip.frames[0, 0, 0] == 15  # rgb8 of equal channels -> the same gray
        np.testing.assert_allclose(clip.forward_cmps, 50.0)


def test_resize_changes_frames_and_camera_together(tmp_path):
    path = tmp_path / "d.mcap"
    truth = write_clips(path, clips=1, frames=4, width=64, height=32)
    with Dataset.open(path) as ds:
        clip = ds.clip("c0", size=(32, 16))
    assert clip.frames.shape == (4, 16, 32)
    assert clip.camera.hfov_deg == pytest.approx(truth["camera"].hfov_deg)
    assert abs(int(clip.frames[0].mean()) - int(truth["frames"]["c0"][0].mean())) <= 2


def test_target_distance_and_direction_from_odometry_and_goal(tmp_path):
    path = tmp_path / "d.mcap"
    write_clips(path, clips=1, frames=2)
    with Dataset.open(path) as ds:
        clip = ds.clip("c0")
    distance_cm, direction_deg = clip.target()
    assert distance_cm[0] == pytest.approx(100 * np.hypot(3.0, 1.0))
    assert direction_deg[0] == pytest.approx(np.degrees(np.arctan2(1.0, 3.0)))


# -- bad input ------------------------------------------------------------------------------

def test_missing_file(tmp_path):
    with pytest.raises(DatasetError, match="no such file"):
        Dataset.open(tmp_path / "nope.mcap")


def test_empty_file(tmp_path):
    (tmp_path / "e.mcap").write_bytes(b"")
    with pytest.raises(DatasetError, match="empty"):
        Dataset.open(tmp_path / "e.mcap")


def test_not_an_mcap_file(tmp_path):
    (tmp_path / "x.mcap").write_text("hello, this is text")
    with pytest.raises(DatasetError, match="not an MCAP file"):
        Dataset.open(tmp_path / "x.mcap")


def test_directory_is_refused_with_a_hint(tmp_path):
    with pytest.raises(DatasetError, match="--from-bag"):
        Dataset.open(tmp_path)


def test_unknown_clip_name_lists_the_clips(tmp_path):
    path = tmp_path / "d.mcap"
    write_clips(path, clips=2, frames=2)
    with Dataset.open(path) as ds, pytest.raises(DatasetError, match=r"no clip named 'c9'; clips are c0, c1"):
        ds.clip("c9")


def test_wrong_topic_is_named(tmp_path):
    path = tmp_path / "d.mcap"
    write_clips(path, clips=1, frames=2)
    with pytest.raises(DatasetError, match="no topic '/camera/nope'"):
        Dataset.open(path, image_topic="/camera/nope")
    with pytest.raises(DatasetError, match="is geometry_msgs/msg/Twist, not a image"):
        Dataset.open(path, image_topic="/cmd_vel")


def test_damaged_beyond_repair_is_an_error(tmp_path):
    path = tmp_path / "d.mcap"
    write_clips(path, clips=1, frames=2)
    head = tmp_path / "head.mcap"
    head.write_bytes(path.read_bytes()[:40])
    with pytest.raises(DatasetError, match="no complete chunk"):
        Dataset.open(head)


def test_a_few_bytes_past_the_magic_is_a_one_line_error(tmp_path):
    path = tmp_path / "d.mcap"
    write_clips(path, clips=1, frames=2)
    for length in (9, 20, 36):
        short = tmp_path / f"s{length}.mcap"
        short.write_bytes(path.read_bytes()[:length])
        with pytest.raises(DatasetError):
            Dataset.open(short)


def test_a_corrupt_chunk_is_a_dataset_error_naming_the_clip(tmp_path):
    path = tmp_path / "d.mcap"
    write_clips(path, clips=3, frames=20, chunk_size=16 * 1024)
    data = bytearray(path.read_bytes())
    with Dataset.open(path) as ds:
        info = ds.clips[1]
        chunk = next(c for c in ds._summary.chunk_indexes
                     if c.message_start_time >= info.start_ns and c.message_end_time < info.end_ns)
    middle = chunk.chunk_start_offset + chunk.chunk_length // 2
    data[middle:middle + 64] = bytes(64)  # zero a stretch of compressed bytes
    path.write_bytes(bytes(data))
    with Dataset.open(path) as ds, pytest.raises(DatasetError, match="clip 'c1' cannot be read, the file is damaged"):
        ds.clip("c1")


def test_open_closes_the_file_when_it_fails(tmp_path):
    import gc
    import warnings

    path = tmp_path / "d.mcap"
    write_clips(path, clips=1, frames=2)
    with warnings.catch_warnings():
        warnings.simplefilter("error", ResourceWarning)
        with pytest.raises(DatasetError):
            Dataset.open(path, image_topic="/nope")
        gc.collect()


def test_a_file_cut_short_and_damaged_in_a_chunk_gives_no_wrong_pixel(tmp_path):
    # the recovery path checks CRCs as the indexed path does: damage is an error or a lost
    # clip, never a changed frame
    path = tmp_path / "full.mcap"
    truth = write_clips(path, clips=6, frames=20, chunk_size=32 * 1024)
    data = bytearray(path.read_bytes())
    for where in (0.1, 0.3, 0.5):
        damaged = bytearray(data[: int(len(data) * 0.8)])
        damaged[int(len(data) * where)] ^= 0xFF
        target = tmp_path / f"damaged{where}.mcap"
        target.write_bytes(bytes(damaged))
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", DatasetWarning)
                ds = Dataset.open(target)
        except DatasetError as error:
            assert str(target) in str(error)
            continue
        by_stamp = {int(t): f for name in truth["frames"]
                    for t, f in zip(truth["stamps"][name], truth["frames"][name])}
        with ds:  # the clips kept (or one clip "all" when the clip records were lost)
            for info in ds.clips:
                try:
                    clip = ds.clip(info.name)
                except DatasetError:
                    continue
                for stamp, frame in zip(clip.stamps_ns, clip.frames):
                    np.testing.assert_array_equal(frame, by_stamp[int(stamp)])
