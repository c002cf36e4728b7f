"""Import ROS 1 ``.bag`` files and ROS 2 bags (sqlite3 ``.db3`` or ``.mcap`` storage).

Bags are read with :class:`rosbags.highlevel.AnyReader` (no ROS install): ROS 1 bags
carry their message definitions, ROS 2 bags without them fall back to the ROS 2
Humble type store. Frames come from one ``sensor_msgs/msg/Image`` or
``CompressedImage`` topic, commands from one ``geometry_msgs/msg/Twist`` or
``TwistStamped`` topic, intrinsics from ``sensor_msgs/msg/CameraInfo``. Every time
is the bag's log (receive) time. Frames are streamed; only the commands (small)
are collected first. Everything is written through
:func:`imitgp.data.importers._common.write_dataset`. User docs:
``docs/importers-bag-tub.md``.
"""

from __future__ import annotations

import contextlib
import itertools
import math
import os
import warnings
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.rosbag1 import ReaderError as Ros1ReaderError
from rosbags.rosbag2 import ReaderError as Ros2ReaderError
from rosbags.typesys import Stores, get_typestore

from imitgp.data import messages as m
from imitgp.data.camera import Camera
from imitgp.data.importers._common import (
    COVERAGE_TOLERANCE_S,
    DEFAULT_SIZE,
    ClipPlan,
    ImportSummary,
    Progress,
    fit_frame,
    write_dataset,
)
from imitgp.data.reader import DatasetWarning
from imitgp.errors import ImportSourceError

__all__ = ["DEFAULT_BAG_HFOV_DEG", "DEFAULT_PLAN", "import_bag", "read_bag_commands"]

# Horizontal field of view assumed when a bag has no usable CameraInfo and none is given.
DEFAULT_BAG_HFOV_DEG = 60.0

_ROS1_MAGIC = b"#ROSBAG V2.0"
_ROS2_STORAGE = (".db3", ".mcap")
_BAG_ERRORS = (AnyReaderError, Ros1ReaderError, Ros2ReaderError)
DEFAULT_PLAN = ClipPlan(gap_s=1.0)  # a pause over 1 s starts a new clip (frozen: a safe shared default)


@dataclass(frozen=True)
class _Topic:
    """One topic of a bag: its type, message count and connections (ROS 1 may have several)."""

    name: str
    msgtype: str
    count: int
    connections: tuple


def _locate(path: Path) -> tuple[Path, str]:
    """The path AnyReader opens and the bag kind ('ROS 1' or 'ROS 2'), or a one-line error."""
    if not path.exists():
        raise ImportSourceError(f"{path}: no such file or folder")
    if path.is_dir():
        if not (path / "metadata.yaml").is_file():
            raise ImportSourceError(
                f"{path}: not a ROS 2 bag folder (no metadata.yaml); pass a ROS 1 .bag file, "
                "a ROS 2 bag folder, or its .db3/.mcap file")
        return path, "ROS 2"
    if path.name == "metadata.yaml":
        return path.parent, "ROS 2"
    suffix = path.suffix.lower()
    if suffix == ".bag":
        with open(path, "rb") as f:
            head = f.read(len(_ROS1_MAGIC))
        if head != _ROS1_MAGIC:
            raise ImportSourceError(f"{path}: not a ROS 1 bag (it does not start with '#ROSBAG V2.0')")
        return path, "ROS 1"
    if suffix in _ROS2_STORAGE:
        # Inside a bag folder, open the folder (its metadata.yaml lists every storage file).
        if (path.parent / "metadata.yaml").is_file():
            return path.parent, "ROS 2"
        return path, "ROS 2"
    raise ImportSourceError(
        f"{path}: not a ROS bag (expected a ROS 1 .bag file, a ROS 2 bag folder with "
        "metadata.yaml, or a .db3/.mcap storage file)")


def _topic_table(reader: AnyReader) -> dict[str, _Topic]:
    grouped: dict[str, list] = {}
    for connection in reader.connections:
        grouped.setdefault(connection.topic, []).append(connection)
    table = {}
    for name, conns in grouped.items():
        types = {c.msgtype for c in conns}
        msgtype = types.pop() if len(types) == 1 else "(mixed types)"
        table[name] = _Topic(name, msgtype, sum(c.msgcount for c in conns), tuple(conns))
    return table


def _listing(topics: dict[str, _Topic]) -> str:
    return ", ".join(f"{t.name} ({t.msgtype})" for t in topics.values()) or "none"


def _choose(source: Path, topics: dict[str, _Topic], asked: str | None, types: Sequence[str],
            what: str, option: str) -> _Topic | None:
    """The topic named ``asked`` (checked), else the only one of ``types``, else None."""
    wanted = " or ".join(types)
    if asked is not None:
        topic = topics.get(asked)
        if topic is None:
            raise ImportSourceError(f"{source}: no topic {asked!r}; topics are {_listing(topics)}")
        if topic.msgtype not in types:
            raise ImportSourceError(
                f"{source}: topic {asked!r} is {topic.msgtype}, but the {what} topic must be "
                f"{wanted}; topics are {_listing(topics)}")
        return topic
    found = [t for t in topics.values() if t.msgtype in types]
    if len(found) > 1:
        raise ImportSourceError(
            f"{source}: several {what} topics ({', '.join(t.name for t in found)}); "
            f"choose one with {option}")
    return found[0] if found else None


def _camera_info_topic(source: Path, topics: dict[str, _Topic], image: _Topic,
                       asked: str | None) -> _Topic | None:
    """The CameraInfo topic of the image topic: named, the only one, or the one of its namespace."""
    if asked is not None:
        return _choose(source, topics, asked, (m.CAMERA_INFO,), "camera info", "camera_info_topic=")
    found = [t for t in topics.values() if t.msgtype == m.CAMERA_INFO]
    if len(found) <= 1:
        return found[0] if found else None
    # /ns/camera_info belongs to /ns/image_raw, /ns/image/compressed...: longest namespace wins.
    scored = sorted(((len(t.name.rsplit("/", 1)[0]), t) for t in found
                     if image.name.startswith(t.name.rsplit("/", 1)[0] + "/")),
                    key=lambda pair: -pair[0])
    if scored and (len(scored) == 1 or scored[0][0] > scored[1][0]):
        return scored[0][1]
    raise ImportSourceError(
        f"{source}: several CameraInfo topics ({', '.join(t.name for t in found)}); "
        "choose one with camera_info_topic=")


def _rel(reader: AnyReader, t_ns: int) -> str:
    """A log time as seconds from the bag's start, for messages."""
    return f"{(t_ns - reader.start_time) / 1e9:.3f} s"


def _read_commands(reader: AnyReader, source: Path, topic: _Topic) -> list[tuple[int, float, float]]:
    stamped = topic.msgtype == m.TWIST_STAMPED
    commands = []
    try:
        for connection, t_ns, raw in reader.messages(connections=list(topic.connections)):
            msg = reader.deserialize(raw, connection.msgtype)
            twist = msg.twist if stamped else msg
            forward, yaw = float(twist.linear.x), float(twist.angular.z)
            if not (math.isfinite(forward) and math.isfinite(yaw)):
                raise ImportSourceError(
                    f"{source}: {topic.name} at {_rel(reader, t_ns)} holds a non-finite command "
                    f"(linear.x={forward}, angular.z={yaw})")
            commands.append((int(t_ns), forward, yaw))
    except _BAG_ERRORS as bad:
        raise ImportSourceError(f"{source}: {topic.name} cannot be read ({bad})") from None
    return commands


def _read_camera(reader: AnyReader, source: Path, topic: _Topic) -> Camera | None:
    """Intrinsics of the first CameraInfo message; None when it is uncalibrated (zero K)."""
    try:
        messages = reader.messages(connections=list(topic.connections))
        try:
            connection, _, raw = next(messages)
        except StopIteration:
            return None
        finally:
            messages.close()
        msg = reader.deserialize(raw, connection.msgtype)
    except _BAG_ERRORS as bad:
        raise ImportSourceError(f"{source}: {topic.name} cannot be read ({bad})") from None
    # ROS 1 definitions spell the matrix K, ROS 2 ones k.
    k = np.asarray(msg.k if hasattr(msg, "k") else msg.K, np.float64).ravel()
    if not (msg.width and msg.height and k.size == 9 and k[0] > 0 and k[4] > 0):
        return None
    return Camera.from_k(msg.width, msg.height, k)


def _gray_frames(reader: AnyReader, source: Path, topic: _Topic) -> Iterator[tuple[int, np.ndarray]]:
    """(log time ns, uint8[H, W]) for every message of the image topic, decoded one at a time."""
    messages = reader.messages(connections=list(topic.connections))
    while True:
        try:
            item = next(messages, None)
            if item is None:
                return
            connection, t_ns, raw = item
            msg = reader.deserialize(raw, connection.msgtype)
        except _BAG_ERRORS as bad:
            raise ImportSourceError(f"{source}: {topic.name} cannot be read ({bad})") from None
        try:
            gray = m.image_to_gray(msg, connection.msgtype)
        except ValueError as bad:
            raise ImportSourceError(
                f"{source}: {topic.name} at {_rel(reader, t_ns)}: {bad}") from None
        yield int(t_ns), gray


def _fitted(reader: AnyReader, first: tuple[int, np.ndarray], rest: Iterator[tuple[int, np.ndarray]],
            source: Path, topic: str, size: tuple[int, int] | None, window: tuple[int, int] | None,
            skipped: list[int]) -> Iterator[tuple[int, np.ndarray]]:
    """Frames at the output size, inside the commanded window (others counted in ``skipped``)."""
    native = first[1].shape
    kept = 0
    for t_ns, gray in itertools.chain([first], rest):
        if window is not None and not window[0] <= t_ns <= window[1]:
            skipped[0] += 1
            continue
        if size is None and gray.shape != native:
            raise ImportSourceError(
                f"{source}: {topic} at {_rel(reader, t_ns)} is {gray.shape[1]}x{gray.shape[0]} but "
                f"earlier frames are {native[1]}x{native[0]}; pass size= (--size) to resize them all")
        kept += 1
        yield t_ns, fit_frame(gray, size)
    if not kept and window is not None:
        raise ImportSourceError(
            f"{source}: no frame of {topic} falls in the commands' span "
            f"({_rel(reader, window[0])} to {_rel(reader, window[1])})")


def _check_options(size: tuple[int, int] | None, hfov_deg: float | None, image_format: str) -> None:
    if image_format not in ("raw", "png"):
        raise ImportSourceError(f"image_format {image_format!r} must be 'raw' or 'png'")
    if size is not None and (len(size) != 2 or int(size[0]) < 1 or int(size[1]) < 1):
        raise ImportSourceError(f"size {size!r} must be (width, height) in pixels, both positive")
    if hfov_deg is not None and not 0.0 < hfov_deg < 180.0:
        raise ImportSourceError(f"hfov_deg {hfov_deg} must be in (0, 180) degrees")


def import_bag(
    path: str | os.PathLike,
    output: str | os.PathLike,
    *,
    image_topic: str | None = None,
    cmd_topic: str | None = None,
    camera_info_topic: str | None = None,
    size: tuple[int, int] | None = DEFAULT_SIZE,
    hfov_deg: float | None = None,
    allow_no_commands: bool = False,
    plan: ClipPlan = DEFAULT_PLAN,
    image_format: Literal["raw", "png"] = "raw",
    progress: Progress | None = None,
) -> ImportSummary:
    """Convert a ROS 1 or ROS 2 bag into an imitgp dataset.

    Parameters
    ----------
    path : path-like
        A ROS 1 ``.bag`` file, a ROS 2 bag folder (with ``metadata.yaml``; sqlite3
        or MCAP storage), or a ROS 2 ``.db3``/``.mcap`` storage file.
    output : path-like
        The dataset file to write (MCAP).
    image_topic : str, optional
        A ``sensor_msgs/msg/Image`` (mono8, 8UC1, rgb8, bgr8, rgba8, bgra8) or
        ``sensor_msgs/msg/CompressedImage`` (JPEG, PNG) topic. Found by type when the
        bag has exactly one such topic.
    cmd_topic : str, optional
        A ``geometry_msgs/msg/Twist`` or ``TwistStamped`` topic: ``linear.x`` is the
        forward speed (m/s), ``angular.z`` the yaw rate (rad/s, left positive).
        Found by type when the bag has exactly one such topic.
    camera_info_topic : str, optional
        A ``sensor_msgs/msg/CameraInfo`` topic. Found by type when there is one, or,
        among several, the one in the image topic's namespace (``/ns/camera_info``
        for ``/ns/image_raw``).
    size : (width, height) or None
        Resize frames to this size (area averaging); None keeps the bag's size.
        Default 320x160.
    hfov_deg : float, optional
        Horizontal field of view in degrees. When given it overrides the
        CameraInfo; when None the first CameraInfo message gives the intrinsics,
        and a bag without a calibrated one is assumed to have a 60 degree lens
        (:data:`DEFAULT_BAG_HFOV_DEG`, with a :class:`DatasetWarning`).
    allow_no_commands : bool
        Import a bag that has images but no command topic: the dataset then holds
        frames only (no ``/cmd_vel`` message; readers see zero commands). Off by
        default, since imitation needs recorded commands.
    plan : ClipPlan
        How frames are cut into clips (default: one clip per recording).
    image_format : {'raw', 'png'}
        How frames are stored: ``raw`` mono8 Image messages (default, fast to read)
        or ``png`` CompressedImage messages (a little smaller, slower to read).
    progress : callable, optional
        Called with the number of frames written so far.

    Returns
    -------
    ImportSummary
        What was written.

    Raises
    ------
    ImportSourceError
        Missing path, not a bag, no or ambiguous image/command topic, a named topic
        that is absent or of the wrong type, an undecodable image, commands that do
        not overlap the frames.

    Notes
    -----
    Times are the bag's log (receive) times, not header stamps. Only frames while
    commands are known are imported: from the first command to 0.5 s
    (``COVERAGE_TOLERANCE_S``) after the last one; frames outside that span are
    skipped with a :class:`DatasetWarning`. A camera's distortion coefficients are
    ignored (the dataset camera is a pinhole). Frames are streamed, one in memory
    at a time.

    Examples
    --------
    >>> import_bag("drive.bag", "drive.mcap", image_topic="/camera/image_raw/compressed")
    ... # doctest: +SKIP
    """
    path = Path(path)
    _check_options(size, hfov_deg, image_format)
    with _open_bag(path) as (reader, kind):
        return _import_open(reader, path, kind, output, image_topic=image_topic, cmd_topic=cmd_topic,
                            camera_info_topic=camera_info_topic, size=size, hfov_deg=hfov_deg,
                            allow_no_commands=allow_no_commands, plan=plan,
                            image_format=image_format, progress=progress)


def read_bag_commands(path: str | os.PathLike, *,
                      cmd_topic: str | None = None) -> list[tuple[int, float, float]]:
    """The velocity commands of a bag, without its images.

    Parameters
    ----------
    path : path-like
        A bag, as for :func:`import_bag`.
    cmd_topic : str, optional
        A ``geometry_msgs/msg/Twist`` or ``TwistStamped`` topic; found by type when
        the bag has exactly one.

    Returns
    -------
    list of (t_ns, forward_mps, yaw_radps)
        Log time (ns), ``linear.x`` (m/s) and ``angular.z`` (rad/s, left positive),
        in log-time order.

    Raises
    ------
    ImportSourceError
        As :func:`import_bag`, or when the bag has no command topic.
    """
    path = Path(path)
    with _open_bag(path) as (reader, _):
        topics = _topic_table(reader)
        cmd = _choose(path, topics, cmd_topic, m.COMMAND_TYPES, "command", "cmd_topic= (--cmd-topic)")
        if cmd is None:
            raise ImportSourceError(
                f"{path}: no command topic ({' or '.join(m.COMMAND_TYPES)}); topics are "
                f"{_listing(topics)}")
        return _read_commands(reader, path, cmd)


@contextlib.contextmanager
def _open_bag(path: Path) -> Iterator[tuple[AnyReader, str]]:
    """An open AnyReader on ``path`` and the bag kind; one-line errors for what is not a bag."""
    target, kind = _locate(path)
    store = Stores.ROS1_NOETIC if kind == "ROS 1" else Stores.ROS2_HUMBLE
    try:
        reader = AnyReader([target], default_typestore=get_typestore(store))
        reader.open()
    except (*_BAG_ERRORS, FileNotFoundError) as bad:
        first = str(bad).strip().splitlines()[0] if str(bad).strip() else type(bad).__name__
        raise ImportSourceError(f"{path}: not a readable {kind} bag ({first.rstrip(':')})") from None
    try:
        yield reader, kind
    finally:
        reader.close()


def _import_open(reader: AnyReader, path: Path, kind: str, output, *, image_topic, cmd_topic,
                 camera_info_topic, size, hfov_deg, allow_no_commands, plan, image_format,
                 progress) -> ImportSummary:
    topics = _topic_table(reader)
    image = _choose(path, topics, image_topic, m.IMAGE_TYPES, "image", "image_topic= (--image-topic)")
    if image is None:
        raise ImportSourceError(
            f"{path}: no image topic ({' or '.join(m.IMAGE_TYPES)}); topics are {_listing(topics)}")
    cmd = _choose(path, topics, cmd_topic, m.COMMAND_TYPES, "command", "cmd_topic= (--cmd-topic)")
    if cmd is None and not allow_no_commands:
        raise ImportSourceError(
            f"{path}: no command topic ({' or '.join(m.COMMAND_TYPES)}); topics are "
            f"{_listing(topics)}; use allow_no_commands=True (--no-commands) to import the frames alone")
    commands = _read_commands(reader, path, cmd) if cmd is not None else []
    if cmd is not None and not commands and not allow_no_commands:
        raise ImportSourceError(f"{path}: command topic {cmd.name} holds no message")

    frames = _gray_frames(reader, path, image)
    first = next(frames, None)
    if first is None:
        raise ImportSourceError(f"{path}: image topic {image.name} holds no message")
    native_h, native_w = first[1].shape
    camera = _camera(reader, path, topics, image, camera_info_topic, hfov_deg, native_w, native_h)
    if size is not None:
        camera = camera.resized(int(size[0]), int(size[1]))
        size = (int(size[0]), int(size[1]))

    window = None
    if commands:
        times = [c[0] for c in commands]
        window = (min(times), max(times) + int(COVERAGE_TOLERANCE_S * 1e9))
    skipped = [0]
    source = f"{kind} bag {path} [{image.name}, {cmd.name if cmd else 'no commands'}]"
    summary = write_dataset(
        output,
        camera=camera,
        source=source,
        frames=_fitted(reader, first, frames, path, image.name, size, window, skipped),
        commands=commands,
        plan=plan,
        image_format=image_format,
        progress=progress,
    )
    if skipped[0]:
        warnings.warn(
            f"{path}: skipped {skipped[0]} frames of {image.name} outside the commands' span "
            f"({_rel(reader, window[0])} to {_rel(reader, window[1])})", DatasetWarning, stacklevel=3)
    return summary


def _camera(reader: AnyReader, path: Path, topics: dict[str, _Topic], image: _Topic,
            camera_info_topic: str | None, hfov_deg: float | None, width: int,
            height: int) -> Camera:
    """The camera of the bag's native frames."""
    if hfov_deg is not None:
        if camera_info_topic is not None:
            _choose(path, topics, camera_info_topic, (m.CAMERA_INFO,), "camera info",
                    "camera_info_topic=")
        return Camera.from_hfov(width, height, float(hfov_deg))
    info = _camera_info_topic(path, topics, image, camera_info_topic)
    camera = _read_camera(reader, path, info) if info is not None else None
    if camera is None:
        warnings.warn(
            f"{path}: no calibrated CameraInfo; assuming a {DEFAULT_BAG_HFOV_DEG:g} degree "
            "horizontal field of view (set it with hfov_deg= or --hfov)", DatasetWarning, stacklevel=4)
        return Camera.from_hfov(width, height, DEFAULT_BAG_HFOV_DEG)
    if (camera.width, camera.height) != (width, height):
        camera = camera.resized(width, height)
    return camera
