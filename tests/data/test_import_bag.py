"""ROS 1 / ROS 2 bag import: the real ROS 1 fixtures, ROS 2 bags written here, bad inputs."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from imitgp.data import Camera, Dataset
from imitgp.data.importers._common import ClipPlan
from imitgp.data.importers.bag import import_bag, read_bag_commands
from imitgp.data.reader import DatasetWarning
from imitgp.errors import ImportSourceError

SHARED_DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data"
ROS1 = SHARED_DATA / "ros1"
T0 = 1_700_000_000_000_000_000  # ns
K = [50.0, 0.0, 19.5, 0.0, 52.0, 14.5, 0.0, 0.0, 1.0]


def _fixture(name: str) -> Path:
    path = ROS1 / name
    if not path.is_file():
        pytest.skip(f"real ROS 1 bag fixture not found at {path}")
    return path


def _one_line_error(match: str, call) -> ImportSourceError:
    with pytest.raises(ImportSourceError, match=match) as info:
        call()
    assert "\n" not in str(info.value)
    return info.value


# -- ROS 2 bags written here ----------------------------------------------------------------

TS = get_typestore(Stores.ROS2_HUMBLE)
_T = TS.types


def _header(t_ns: int):
    return _T["std_msgs/msg/Header"](
        stamp=_T["builtin_interfaces/msg/Time"](sec=t_ns // 10**9, nanosec=t_ns % 10**9), frame_id="cam")


def _image(t_ns: int, pixels: np.ndarray, encoding: str):
    height, width = pixels.shape[:2]
    step = pixels.size // height
    return _T["sensor_msgs/msg/Image"](header=_header(t_ns), height=height, width=width,
                                       encoding=encoding, is_bigendian=0, step=step,
                                       data=pixels.reshape(-1).copy())


def _twist_stamped(t_ns: int, forward: float, yaw: float):
    v3 = _T["geometry_msgs/msg/Vector3"]
    twist = _T["geometry_msgs/msg/Twist"](linear=v3(x=forward, y=0.0, z=0.0), angular=v3(x=0.0, y=0.0, z=yaw))
    return _T["geometry_msgs/msg/TwistStamped"](header=_header(t_ns), twist=twist)


def _camera_info(t_ns: int, width: int, height: int):
    roi = _T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0,
                                                 do_rectify=False)
    return _T["sensor_msgs/msg/CameraInfo"](
        header=_header(t_ns), height=height, width=width, distortion_model="plumb_bob",
        d=np.zeros(5), k=np.array(K), r=np.eye(3).ravel(), p=np.zeros(12), binning_x=0, binning_y=0,
        roi=roi)


def _write_ros2_bag(folder: Path, storage: StoragePlugin, *, n: int = 20, encoding: str = "mono8",
                    camera_info: bool = True, commands: bool = True, cmd_span=(0, None),
                    second_image_topic: bool = False, other_camera_info: bool = False,
                    gap_after: int | None = None, seed: int = 0):
    """n frames 40x30 at 10 Hz, TwistStamped at 20 Hz, one CameraInfo; returns what was written.

    ``cmd_span`` is (first, last) command time in ns after T0 (last None: past the last frame).
    """
    rng = np.random.default_rng(seed)
    channels = {"mono8": 1, "rgb8": 3, "bgr8": 3}[encoding]
    frames, frame_times, cmds = [], [], []
    with Writer(folder, version=9, storage_plugin=storage) as writer:
        img = writer.add_connection("/cam/image_raw", "sensor_msgs/msg/Image", typestore=TS)
        if second_image_topic:
            img2 = writer.add_connection("/cam2/image_raw", "sensor_msgs/msg/Image", typestore=TS)
        if camera_info:
            info = writer.add_connection("/cam/camera_info", "sensor_msgs/msg/CameraInfo", typestore=TS)
            writer.write(info, T0, TS.serialize_cdr(_camera_info(T0, 40, 30), "sensor_msgs/msg/CameraInfo"))
        if other_camera_info:  # another camera's, with other intrinsics
            other = writer.add_connection("/other/camera_info", "sensor_msgs/msg/CameraInfo", typestore=TS)
            writer.write(other, T0, TS.serialize_cdr(_camera_info(T0, 80, 60), "sensor_msgs/msg/CameraInfo"))
        if commands:
            cmd = writer.add_connection("/cmd_vel", "geometry_msgs/msg/TwistStamped", typestore=TS)
        # Messages in log-time order: a command every 50 ms, a frame every 100 ms.
        events = []
        for i in range(n):
            t = T0 + 100_000_000 * i + (2_000_000_000 if gap_after is not None and i > gap_after else 0)
            events.append((t + 1, "frame", i))
        last_frame = events[-1][0]
        hi = T0 + cmd_span[1] if cmd_span[1] is not None else last_frame + 50_000_000
        if commands:
            t = T0 + cmd_span[0]
            k = 0
            while t <= hi:
                events.append((t, "cmd", k))
                t += 50_000_000
                k += 1
        for t, kind, i in sorted(events):
            if kind == "cmd":
                forward, yaw = 0.1 + 0.01 * i, math.sin(i / 5)
                writer.write(cmd, t, TS.serialize_cdr(_twist_stamped(t, forward, yaw),
                                                      "geometry_msgs/msg/TwistStamped"))
                cmds.append((t, forward, yaw))
            else:
                pixels = rng.integers(0, 256, (30, 40, channels) if channels > 1 else (30, 40),
                                      dtype=np.uint8)
                msg = _image(t, pixels, encoding)
                writer.write(img, t, TS.serialize_cdr(msg, "sensor_msgs/msg/Image"))
                if second_image_topic:
                    writer.write(img2, t, TS.serialize_cdr(msg, "sensor_msgs/msg/Image"))
                frames.append(pixels)
                frame_times.append(t)
    return frames, np.asarray(frame_times, np.int64), cmds


STORAGES = [pytest.param(StoragePlugin.SQLITE3, id="sqlite3"), pytest.param(StoragePlugin.MCAP, id="mcap")]


@pytest.mark.parametrize("storage", STORAGES)
def test_ros2_bag_round_trip_is_exact(tmp_path, storage):
    frames, times, cmds = _write_ros2_bag(tmp_path / "bag", storage)
    out = tmp_path / "out.mcap"
    summary = import_bag(tmp_path / "bag", out, size=None)
    assert (summary.frames, summary.commands, summary.clips) == (len(frames), len(cmds), 1)
    assert summary.camera == Camera.from_k(40, 30, K)
    with Dataset.open(out) as ds:
        assert ds.camera == Camera.from_k(40, 30, K)
        clip = ds.clip(ds.clips[0].name)
    np.testing.assert_array_equal(clip.frames, np.stack(frames))
    np.testing.assert_array_equal(clip.stamps_ns, times)
    # The last command at or before each frame.
    cmd_times = np.array([c[0] for c in cmds])
    last = np.searchsorted(cmd_times, times, side="right") - 1
    np.testing.assert_allclose(clip.forward_cmps, [cmds[i][1] * 100 for i in last])
    np.testing.assert_allclose(clip.yaw_degps, [math.degrees(cmds[i][2]) for i in last])


def test_ros2_bag_storage_file_and_metadata_yaml_are_accepted(tmp_path):
    frames, _, _ = _write_ros2_bag(tmp_path / "bag", StoragePlugin.MCAP, n=5)
    (storage_file,) = (tmp_path / "bag").glob("*.mcap")
    for k, path in enumerate([storage_file, tmp_path / "bag" / "metadata.yaml"]):
        assert import_bag(path, tmp_path / f"out{k}.mcap", size=None).frames == len(frames)


@pytest.mark.parametrize("encoding,code", [("rgb8", cv2.COLOR_RGB2GRAY), ("bgr8", cv2.COLOR_BGR2GRAY)])
def test_color_images_become_gray_and_resize(tmp_path, encoding, code):
    frames, _, _ = _write_ros2_bag(tmp_path / "bag", StoragePlugin.MCAP, n=4, encoding=encoding)
    out = tmp_path / "out.mcap"
    summary = import_bag(tmp_path / "bag", out, size=(20, 10))
    assert summary.camera == Camera.from_k(40, 30, K).resized(20, 10)
    with Dataset.open(out) as ds:
        clip = ds.clip(ds.clips[0].name)
    expected = [cv2.resize(cv2.cvtColor(f, code), (20, 10), interpolation=cv2.INTER_AREA) for f in frames]
    np.testing.assert_array_equal(clip.frames, np.stack(expected))


def test_gap_plan_cuts_clips(tmp_path):
    _write_ros2_bag(tmp_path / "bag", StoragePlugin.MCAP, n=10, gap_after=4)
    summary = import_bag(tmp_path / "bag", tmp_path / "out.mcap", size=None, plan=ClipPlan(gap_s=1.0))
    assert summary.clips == 2
    with Dataset.open(tmp_path / "out.mcap") as ds:
        assert [c.frames for c in ds.clips] == [5, 5]


def test_no_camera_info_falls_back_to_60_degrees_or_hfov(tmp_path):
    _write_ros2_bag(tmp_path / "bag", StoragePlugin.MCAP, n=3, camera_info=False)
    with pytest.warns(DatasetWarning, match="60 degree"):
        summary = import_bag(tmp_path / "bag", tmp_path / "a.mcap", size=None)
    assert math.isclose(summary.camera.hfov_deg, 60.0)
    summary = import_bag(tmp_path / "bag", tmp_path / "b.mcap", size=None, hfov_deg=90.0)
    assert math.isclose(summary.camera.hfov_deg, 90.0)


def test_camera_info_of_the_image_namespace_is_chosen(tmp_path):
    _write_ros2_bag(tmp_path / "bag", StoragePlugin.MCAP, n=3, other_camera_info=True)
    summary = import_bag(tmp_path / "bag", tmp_path / "a.mcap", size=None)
    assert summary.camera == Camera.from_k(40, 30, K)
    summary = import_bag(tmp_path / "bag", tmp_path / "b.mcap", size=None,
                         camera_info_topic="/other/camera_info")
    assert summary.camera == Camera.from_k(80, 60, K).resized(40, 30)


def test_hfov_overrides_camera_info(tmp_path):
    _write_ros2_bag(tmp_path / "bag", StoragePlugin.MCAP, n=3)
    summary = import_bag(tmp_path / "bag", tmp_path / "out.mcap", size=None, hfov_deg=70.0)
    assert summary.camera == Camera.from_hfov(40, 30, 70.0)


def test_frames_outside_the_commands_are_skipped(tmp_path):
    # Commands only from 0.5 s to 1.0 s; frames every 0.1 s over 2 s.
    _write_ros2_bag(tmp_path / "bag", StoragePlugin.MCAP, n=20, cmd_span=(500_000_000, 1_000_000_000))
    with pytest.warns(DatasetWarning, match="skipped 10 frames"):
        summary = import_bag(tmp_path / "bag", tmp_path / "out.mcap", size=None)
    assert summary.frames == 10  # frames from the first command to 0.5 s after the last one


def test_frames_without_commands_need_the_option(tmp_path):
    _write_ros2_bag(tmp_path / "bag", StoragePlugin.MCAP, n=3, commands=False)
    _one_line_error("no command topic.*allow_no_commands",
                    lambda: import_bag(tmp_path / "bag", tmp_path / "a.mcap"))
    summary = import_bag(tmp_path / "bag", tmp_path / "b.mcap", allow_no_commands=True)
    assert (summary.frames, summary.commands) == (3, 0)


def test_ambiguous_image_topics_are_listed(tmp_path):
    _write_ros2_bag(tmp_path / "bag", StoragePlugin.MCAP, n=3, second_image_topic=True)
    _one_line_error(r"several image topics \(/cam/image_raw, /cam2/image_raw\); choose one with image_topic= \(--image-topic\)",
                    lambda: import_bag(tmp_path / "bag", tmp_path / "a.mcap"))
    assert import_bag(tmp_path / "bag", tmp_path / "b.mcap", image_topic="/cam2/image_raw").frames == 3


def test_wrong_topics_are_refused_with_the_topic_list(tmp_path):
    _write_ros2_bag(tmp_path / "bag", StoragePlugin.MCAP, n=3)
    bag = tmp_path / "bag"
    err = _one_line_error("no topic '/camera/image_raw'",
                          lambda: import_bag(bag, tmp_path / "a.mcap", image_topic="/camera/image_raw"))
    assert "/cam/image_raw (sensor_msgs/msg/Image)" in str(err)
    _one_line_error("topic '/cmd_vel' is geometry_msgs/msg/TwistStamped, but the image topic must be",
                    lambda: import_bag(bag, tmp_path / "a.mcap", image_topic="/cmd_vel"))
    _one_line_error("topic '/cam/image_raw' is sensor_msgs/msg/Image, but the command topic must be",
                    lambda: import_bag(bag, tmp_path / "a.mcap", cmd_topic="/cam/image_raw"))
    assert not (tmp_path / "a.mcap").exists()


# -- the real ROS 1 bags -------------------------------------------------------------------------


def _ros1_image_and_info(path: Path):
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS1_NOETIC)) as reader:
        by_type = {c.msgtype: c for c in reader.connections}
        _, _, raw = next(reader.messages([by_type["sensor_msgs/msg/CompressedImage"]]))
        jpeg = reader.deserialize(raw, "sensor_msgs/msg/CompressedImage").data
        _, _, raw = next(reader.messages([by_type["sensor_msgs/msg/CameraInfo"]]))
        info = reader.deserialize(raw, "sensor_msgs/msg/CameraInfo")
    return cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_GRAYSCALE), info


def test_raspicam_bag_without_commands_is_refused(tmp_path):
    bag = _fixture("aruco_images.bag")
    _one_line_error(r"aruco_images.bag: no command topic .*CompressedImage.*allow_no_commands",
                    lambda: import_bag(bag, tmp_path / "out.mcap"))


@pytest.mark.parametrize("name,width,height", [("aruco_images.bag", 1280, 960),
                                               ("aruco_marker.bag", 1280, 720)])
def test_raspicam_bag_keeps_its_intrinsics(tmp_path, name, width, height):
    bag = _fixture(name)
    gray, info = _ros1_image_and_info(bag)
    out = tmp_path / "out.mcap"
    summary = import_bag(bag, out, size=None, allow_no_commands=True)
    calibrated = Camera.from_k(width, height, info.K)
    assert (summary.frames, summary.commands, summary.camera) == (1, 0, calibrated)
    with pytest.warns(DatasetWarning, match="commands read as zero"):
        ds = Dataset.open(out)
    with ds:
        assert ds.camera == calibrated
        clip = ds.clip(ds.clips[0].name)
    np.testing.assert_array_equal(clip.frames[0], gray)
    assert clip.forward_cmps.tolist() == [0.0]


def test_raspicam_bag_resized_to_default(tmp_path):
    bag = _fixture("aruco_images.bag")
    _, info = _ros1_image_and_info(bag)
    summary = import_bag(bag, tmp_path / "out.mcap", allow_no_commands=True)
    assert summary.camera == Camera.from_k(1280, 960, info.K).resized(320, 160)
    with pytest.warns(DatasetWarning, match="commands read as zero"):
        ds = Dataset.open(tmp_path / "out.mcap")
    with ds:
        assert ds.clip(ds.clips[0].name).frames.shape == (1, 160, 320)


def test_turtlesim_twist_is_read(tmp_path):
    bag = _fixture("turtlesim_teleop.bag")
    commands = read_bag_commands(bag, cmd_topic="/turtle1/cmd_vel")
    assert len(commands) == 357
    assert [c[0] for c in commands] == sorted(c[0] for c in commands)
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS1_NOETIC)) as reader:
        conns = [c for c in reader.connections if c.topic == "/turtle1/cmd_vel"]
        expected = [(t, float(msg.linear.x), float(msg.angular.z))
                    for c, t, raw in reader.messages(conns)
                    for msg in [reader.deserialize(raw, c.msgtype)]]
    assert commands == expected
    assert any(c[1] != 0 for c in commands) and any(c[2] != 0 for c in commands)


def test_turtlesim_commands_are_ambiguous_and_it_has_no_images(tmp_path):
    bag = _fixture("turtlesim_teleop.bag")
    _one_line_error(r"several command topics \(/turtle2/cmd_vel, /turtle1/cmd_vel\); choose one with cmd_topic= \(--cmd-topic\)",
                    lambda: read_bag_commands(bag))
    err = _one_line_error("no image topic", lambda: import_bag(bag, tmp_path / "out.mcap",
                                                               cmd_topic="/turtle1/cmd_vel"))
    assert "/turtle1/cmd_vel (geometry_msgs/msg/Twist)" in str(err)
    assert not (tmp_path / "out.mcap").exists()


# -- not bags ----------------------------------------------------------------------------------------


def test_missing_path(tmp_path):
    _one_line_error("no such file or folder", lambda: import_bag(tmp_path / "x.bag", tmp_path / "o.mcap"))


@pytest.mark.parametrize("name,content,match", [
    ("x.bag", b"hello", "not a ROS 1 bag"),
    ("x.db3", b"hello", "not a readable ROS 2 bag"),
    ("x.mcap", b"hello", "not a readable ROS 2 bag"),
    ("x.txt", b"hello", "not a ROS bag"),
])
def test_not_a_bag(tmp_path, name, content, match):
    (tmp_path / name).write_bytes(content)
    _one_line_error(match, lambda: import_bag(tmp_path / name, tmp_path / "o.mcap"))
    assert not (tmp_path / "o.mcap").exists()


def test_folder_without_metadata(tmp_path):
    _one_line_error("no metadata.yaml", lambda: import_bag(tmp_path, tmp_path / "o.mcap"))


def test_bad_options(tmp_path):
    _one_line_error("hfov_deg", lambda: import_bag(tmp_path, tmp_path / "o.mcap", hfov_deg=0.0))
    _one_line_error("size", lambda: import_bag(tmp_path, tmp_path / "o.mcap", size=(0, 10)))


def test_png_storage_round_trip_is_exact(tmp_path):
    frames, _, _ = _write_ros2_bag(tmp_path / "bag", StoragePlugin.MCAP, n=4)
    import_bag(tmp_path / "bag", tmp_path / "out.mcap", size=None, image_format="png")
    with Dataset.open(tmp_path / "out.mcap") as ds:
        assert ds.image_topic == "/camera/image_raw/compressed"
        np.testing.assert_array_equal(ds.clip(ds.clips[0].name).frames, np.stack(frames))
