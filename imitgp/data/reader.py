"""Reading imitgp datasets: an indexed clip reader over MCAP files.

:meth:`Dataset.open` reads the footer, the summary (schemas, channels, statistics,
chunk index) and the clip metadata records, nothing else. :meth:`Dataset.clip`
then reads one clip's time range through the chunk index, so reading clip *k* of a
long file decodes only the chunks that overlap it (plus, when needed, a look back
for the last command before its first frame).

A file cut short (an interrupted recording or copy) has no summary. It is then
read once, record by record, keeping every message of every complete chunk; clips
whose frames all survived are kept, the others are reported lost in a
:class:`DatasetWarning`.
"""

from __future__ import annotations

import io
import json
import math
import os
import struct
import warnings
from bisect import bisect_left
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Self

import cv2
import numpy as np
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Channel, Message, MessageIndex, Metadata, Schema
from mcap.stream_reader import CRCValidationError, StreamReader
from mcap_ros2.decoder import DecoderFactory

from imitgp.data import messages as m
from imitgp.data.camera import Camera
from imitgp.data.format import (
    CLIP_INDEX_RECORD,
    DATASET_RECORD,
    FORMAT_NAME,
    FORMAT_VERSION,
    ClipInfo,
    is_clip_record,
)
from imitgp.data.units import m_to_cm, mps_to_cmps, rad_to_deg, radps_to_degps
from imitgp.errors import DatasetError

__all__ = ["Clip", "Dataset", "DatasetWarning", "TopicInfo"]

_MAGIC = b"\x89MCAP0\r\n"
_WHOLE_FILE_CLIP = "all"
# Look-back windows (s) tried, in order, for the last command before a clip's first frame.
_LOOKBACK_S = (1.0, 4.0, 16.0, 64.0, math.inf)


# What reading a damaged chunk raises (a corrupt compressed block, a cut record).
_DAMAGE = (McapError, CRCValidationError, struct.error, EOFError, OSError, RuntimeError, zstandard.ZstdError)


class DatasetWarning(UserWarning):
    """Something was lost or guessed while reading a dataset (the data that is kept is sound)."""


@dataclass(frozen=True)
class TopicInfo:
    """One topic of a dataset: its ROS 2 type and message count."""

    topic: str
    datatype: str
    count: int


@dataclass(frozen=True, eq=False)
class Clip:
    """One clip in memory, commands aligned to its frames.

    Every per-frame array has length T, the number of frames. Commands, poses and
    goals are the last message at or before each frame's time (zero command, and
    NaN pose or goal, before the first one).

    Attributes
    ----------
    name : str
        The clip's name.
    frames : uint8[T, H, W]
        Gray images.
    stamps_ns : int64[T]
        Log times of the frames, ns.
    forward_cmps : float64[T]
        Recorded forward speed, cm/s (``/cmd_vel`` linear.x, m/s in the file).
    yaw_degps : float64[T]
        Recorded yaw rate, deg/s, left positive (angular.z, rad/s in the file).
    camera : Camera
        Intrinsics of ``frames`` (resized with them).
    pose : float64[T, 3] or None
        Odometry x, y (m) and heading (rad, CCW positive), when ``/odom`` was recorded.
    goal : float64[T, 2] or None
        Target point x, y (m, odometry frame), when ``/goal`` was recorded.
    """

    name: str
    frames: np.ndarray
    stamps_ns: np.ndarray
    forward_cmps: np.ndarray
    yaw_degps: np.ndarray
    camera: Camera
    pose: np.ndarray | None = None
    goal: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.stamps_ns)

    @property
    def times_s(self) -> np.ndarray:
        """Frame times in seconds from the clip's first frame."""
        return (self.stamps_ns - self.stamps_ns[0]) / 1e9 if len(self) else np.zeros(0)

    @property
    def dt_s(self) -> np.ndarray:
        """Time since the previous frame, s (the first frame repeats the second's interval)."""
        t = self.times_s
        if len(t) < 2:
            return np.full(len(t), 0.1)
        d = np.diff(t)
        return np.concatenate([d[:1], d])

    def target(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Distance (cm) and direction (deg, left positive) of the goal from the robot.

        None unless both odometry and goal were recorded.
        """
        if self.pose is None or self.goal is None:
            return None
        dx = self.goal[:, 0] - self.pose[:, 0]
        dy = self.goal[:, 1] - self.pose[:, 1]
        bearing = np.arctan2(dy, dx) - self.pose[:, 2]
        bearing = (bearing + np.pi) % (2 * np.pi) - np.pi
        return m_to_cm(np.hypot(dx, dy)), rad_to_deg(bearing)


class _CountingFile(io.FileIO):
    """A raw file that counts the bytes read from it (for tests and benchmarks)."""

    bytes_read = 0

    def readinto(self, buffer) -> int | None:  # type: ignore[override]
        n = super().readinto(buffer)
        self.bytes_read += n or 0
        return n


@dataclass
class _Recovered:
    """What a record-by-record read of a damaged file kept."""

    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    messages: list[Message] = field(default_factory=list)
    metadata: list[Metadata] = field(default_factory=list)
    complete: bool = False
    stopped_at: int = 0
    problem: str = ""


def _check_path(path: Path) -> None:
    if not path.exists():
        raise DatasetError(f"{path}: no such file")
    if path.is_dir():
        raise DatasetError(
            f"{path}: is a directory, not an MCAP file "
            "(to convert a ROS 2 bag folder use: imitgp record --from-bag)"
        )
    if path.stat().st_size == 0:
        raise DatasetError(f"{path}: the file is empty")
    with open(path, "rb") as f:
        head = f.read(len(_MAGIC))
    if head != _MAGIC:
        raise DatasetError(f"{path}: not an MCAP file (it does not start with the MCAP magic bytes)")


def _recover(stream) -> _Recovered:
    """Read a file record by record, keeping what complete records hold."""
    found = _Recovered()
    stream.seek(0)
    # CRCs checked here too: a damaged chunk ends the recovery, it does not give wrong pixels
    reader = StreamReader(stream, skip_magic=False, validate_crcs=True, record_size_limit=1 << 31)
    try:
        for record in reader.records:
            if isinstance(record, Schema):
                found.schemas[record.id] = record
            elif isinstance(record, Channel):
                found.channels[record.id] = record
            elif isinstance(record, Message):
                found.messages.append(record)
            elif isinstance(record, Metadata):
                found.metadata.append(record)
        found.complete = True
    except (McapError, CRCValidationError, struct.error, ValueError, EOFError, OSError, RuntimeError,
            zstandard.ZstdError) as problem:
        # A cut-short chunk: EndOfFile or, inside a partial chunk, a struct/zstd error; a
        # damaged one: its CRC.
        found.problem = type(problem).__name__
    found.stopped_at = stream.tell()
    found.messages.sort(key=lambda msg: msg.log_time)
    return found


class Dataset:
    """An imitgp dataset (or any ROS 2 MCAP bag) opened for reading clips.

    Use :meth:`open`; close it (or use it as a context manager) when done.

    Attributes
    ----------
    path : Path
        The file.
    topics : dict of str to TopicInfo
        Every channel's topic, type and message count.
    image_topic, cmd_topic : str or None
        The topics frames and commands are read from.
    start_ns, end_ns : int
        Log time of the first and last message.
    clips : list of ClipInfo
        Named clips (from metadata), or one clip ``all`` spanning the file.
    format_version : int or None
        The imitgp format version, None for a plain ROS 2 bag.
    recovered : bool
        True when the file was damaged and read record by record.
    warnings : list of str
        What was lost or guessed while opening.
    """

    def __init__(self) -> None:  # use Dataset.open
        self._file: _CountingFile | None = None
        self._reader: SeekingReader | None = None
        self._recovered: _Recovered | None = None
        self._decoders = DecoderFactory()
        self._camera: Camera | None = None
        self._camera_known = False  # the dataset record's camera, else CameraInfo, read once
        self.warnings: list[str] = []

    # -- opening --------------------------------------------------------------------------

    @classmethod
    def open(
        cls,
        path: str | os.PathLike,
        *,
        image_topic: str | None = None,
        cmd_topic: str | None = None,
    ) -> Dataset:
        """Open a dataset, reading only its summary and clip index.

        Parameters
        ----------
        path : path-like
            An MCAP file.
        image_topic, cmd_topic : str, optional
            Topics to read frames and commands from; found by type when omitted
            (an imitgp file's standard topics come first).

        Raises
        ------
        DatasetError
            Missing, empty, not MCAP, no image topic, or an unknown topic asked for.
        """
        ds = cls()
        ds.path = Path(path)
        _check_path(ds.path)
        ds._file = _CountingFile(ds.path, "rb")
        stream = io.BufferedReader(ds._file)
        ds._stream = stream
        try:
            try:
                ds._open_indexed(stream)
            except (McapError, struct.error, ValueError, EOFError, OSError):
                ds._open_recovered(stream)
            ds._choose_topics(image_topic, cmd_topic)
            ds._read_clip_index()
        except BaseException:
            ds.close()  # no file left open behind an error
            raise
        return ds

    def _open_indexed(self, stream) -> None:
        reader = SeekingReader(stream, decoder_factories=[self._decoders], record_size_limit=1 << 31,
                               validate_crcs=True)  # a corrupt chunk is an error, not wrong pixels
        summary = reader.get_summary()
        if summary is None or not summary.chunk_indexes and summary.statistics is None:
            raise McapError("no summary")
        self._reader = reader
        self._summary = summary
        self._schemas = summary.schemas
        self._channels = summary.channels
        stats = summary.statistics
        counts = stats.channel_message_counts if stats else {}
        self.start_ns = stats.message_start_time if stats else 0
        self.end_ns = stats.message_end_time if stats else 0
        self.topics = self._topic_table(counts)
        self._metadata = self._read_metadata(stream, summary)
        self.recovered = False

    @staticmethod
    def _read_metadata(stream, summary) -> list[Metadata]:
        """The dataset record and the clip index: two seeks, not one per clip."""
        names = {index.name for index in summary.metadata_indexes}
        wanted = {DATASET_RECORD, CLIP_INDEX_RECORD} if CLIP_INDEX_RECORD in names else names
        records = []
        for index in summary.metadata_indexes:
            if index.name in wanted:
                stream.seek(index.offset)
                record = next(StreamReader(stream, skip_magic=True, record_size_limit=1 << 31).records)
                if isinstance(record, Metadata):
                    records.append(record)
        return records

    def _open_recovered(self, stream) -> None:
        found = _recover(stream)
        self._recovered = found
        self._schemas = found.schemas
        self._channels = found.channels
        counts: dict[int, int] = {}
        for msg in found.messages:
            counts[msg.channel_id] = counts.get(msg.channel_id, 0) + 1
        self.topics = self._topic_table(counts)
        self.start_ns = found.messages[0].log_time if found.messages else 0
        self.end_ns = found.messages[-1].log_time if found.messages else 0
        self._metadata = found.metadata
        self._recovered_times = np.fromiter((msg.log_time for msg in found.messages), np.int64,
                                            len(found.messages))
        self.recovered = True
        if not found.messages:
            raise DatasetError(f"{self.path}: the MCAP file is damaged and holds no complete chunk")
        if not found.complete:
            size = self.path.stat().st_size
            self._warn(
                f"{self.path}: the file is cut short ({size} bytes, no summary); "
                f"kept {len(found.messages)} messages from complete chunks, up to "
                f"t={(self.end_ns - self.start_ns) / 1e9:.2f} s; the rest is lost"
            )

    def _topic_table(self, counts: dict[int, int]) -> dict[str, TopicInfo]:
        table = {}
        for cid, channel in sorted(self._channels.items()):
            schema = self._schemas.get(channel.schema_id)
            datatype = _ros2_name(schema.name) if schema else "(no schema)"
            table[channel.topic] = TopicInfo(channel.topic, datatype, counts.get(cid, 0))
        return table

    def _choose_topics(self, image_topic: str | None, cmd_topic: str | None) -> None:
        self.image_topic = self._pick_topic(
            image_topic, m.IMAGE_TYPES, (m.IMAGE_TOPIC, m.COMPRESSED_IMAGE_TOPIC), "image", True)
        self.cmd_topic = self._pick_topic(cmd_topic, m.COMMAND_TYPES, (m.CMD_TOPIC,), "command", False)
        self.camera_info_topic = self._pick_topic(None, (m.CAMERA_INFO,), (m.CAMERA_INFO_TOPIC,),
                                                  "camera info", False)
        self.odom_topic = self._pick_topic(None, (m.ODOMETRY,), (m.ODOM_TOPIC,), "odometry", False)
        self.goal_topic = self._pick_topic(None, (m.POINT_STAMPED,), (m.GOAL_TOPIC,), "goal", False)
        if self.cmd_topic is None:
            self._warn(f"{self.path}: no Twist or TwistStamped topic; recorded commands read as zero")

    def _pick_topic(self, asked: str | None, types: Sequence[str], standard: Sequence[str],
                    what: str, required: bool) -> str | None:
        if asked is not None:
            info = self.topics.get(asked)
            if info is None:
                raise DatasetError(
                    f"{self.path}: no topic {asked!r}; topics are {', '.join(self.topics) or 'none'}")
            if info.datatype not in types:
                raise DatasetError(
                    f"{self.path}: topic {asked!r} is {info.datatype}, not a {what} ({' or '.join(types)})")
            return asked
        for topic in standard:
            if topic in self.topics and self.topics[topic].datatype in types:
                return topic
        candidates = [t.topic for t in self.topics.values() if t.datatype in types]
        if len(candidates) == 1:
            return candidates[0]
        if len(candidates) > 1:
            option = {"image": "image_topic", "command": "cmd_topic"}.get(what)
            if option is None:
                return None
            raise DatasetError(
                f"{self.path}: several {what} topics ({', '.join(candidates)}); choose one with {option}")
        if required:
            raise DatasetError(
                f"{self.path}: no {what} topic ({' or '.join(types)}); "
                f"topics are {', '.join(self.topics) or 'none'}")
        return None

    def _read_clip_index(self) -> None:
        self.format_version: int | None = None
        self.source = ""
        self.mapping: dict | None = None
        clips: list[ClipInfo] = []
        for record in self._metadata:
            if record.name == DATASET_RECORD and record.metadata.get("format") == FORMAT_NAME:
                version = record.metadata.get("format_version", "0")
                if not version.isdigit():
                    raise DatasetError(f"{self.path}: format version {version!r} is not a number; the file "
                                       "was not written by imitgp, or is damaged")
                self.format_version = int(version)
                self.source = record.metadata.get("source", "")
                self._camera = _camera_from_json(record.metadata.get("camera"))
                self._camera_known = self._camera is not None
                self.mapping = _mapping_from_json(record.metadata.get("mapping"), self._warn, self.path)
            elif is_clip_record(record.name) or record.name == CLIP_INDEX_RECORD:
                try:
                    if is_clip_record(record.name):  # imitgp/clip/<name> (older: imitgp/clip)
                        clips.append(ClipInfo.from_metadata(record.metadata))
                    elif not self.recovered:  # recovery reads the per-clip records
                        clips.extend(ClipInfo.from_metadata(c) for c in json.loads(record.metadata["clips"]))
                except (ValueError, KeyError, TypeError) as bad:
                    self._warn(f"{self.path}: a clip record is malformed ({bad}); it is skipped")
        if self.format_version is not None and self.format_version > FORMAT_VERSION:
            self._warn(f"{self.path}: format version {self.format_version} is newer than this "
                       f"imitgp reads ({FORMAT_VERSION}); upgrade imitgp if reading fails")
        clips = self._sound(clips)
        if self.recovered:
            clips = self._surviving(clips)
        clips.sort(key=lambda c: c.start_ns)
        if not clips:
            frames = self.topics[self.image_topic].count
            clips = [ClipInfo(_WHOLE_FILE_CLIP, self.start_ns, self.end_ns + 1, frames)]
        self._clips = {c.name: c for c in clips}

    def _sound(self, clips: list[ClipInfo]) -> list[ClipInfo]:
        """One record per clip name (the per-clip records and the index repeat each other);
        a clip that ends before it starts or lies outside every message is skipped with a
        warning; one name for different time ranges is refused."""
        by_name: dict[str, ClipInfo] = {}
        for clip in clips:
            known = by_name.get(clip.name)
            if known is not None and (known.start_ns, known.end_ns) != (clip.start_ns, clip.end_ns):
                raise DatasetError(f"{self.path}: the clip name {clip.name!r} is given to more than one time "
                                   "range; names must be unique (rewrite the clip records)")
            by_name[clip.name] = clip
        kept = []
        for clip in by_name.values():
            if clip.end_ns <= clip.start_ns:
                self._warn(f"{self.path}: clip {clip.name!r} ends before it starts; it is skipped")
            elif clip.end_ns <= self.start_ns or clip.start_ns > self.end_ns:
                self._warn(f"{self.path}: clip {clip.name!r} lies outside the recording "
                           f"({(clip.start_ns - self.start_ns) / 1e9:.2f} s from its start); it is skipped")
            else:
                kept.append(clip)
        return kept

    def _surviving(self, clips: list[ClipInfo]) -> list[ClipInfo]:
        times = self._frame_times_recovered()
        kept, lost = [], []
        for clip in clips:
            n = bisect_left(times, clip.end_ns) - bisect_left(times, clip.start_ns)
            (kept if n == clip.frames else lost).append(clip)
        if lost:
            self._warn(f"{self.path}: clips lost with the damaged part: "
                       f"{', '.join(c.name for c in lost)} (kept {len(kept)} complete clips)")
        return kept

    def _warn(self, message: str) -> None:
        self.warnings.append(message)
        warnings.warn(message, DatasetWarning, stacklevel=3)

    # -- index facts ----------------------------------------------------------------------

    @property
    def clips(self) -> list[ClipInfo]:
        """The clips, in time order."""
        return list(self._clips.values())

    @property
    def duration_s(self) -> float:
        return (self.end_ns - self.start_ns) / 1e9

    @property
    def frame_count(self) -> int:
        return self.topics[self.image_topic].count

    @property
    def bytes_read(self) -> int:
        """Bytes read from the file so far (the index read by :meth:`open` included)."""
        return self._file.bytes_read if self._file else 0

    @property
    def chunk_count(self) -> int:
        return len(self._summary.chunk_indexes) if self._reader else 0

    def chunks_overlapping(self, start_ns: int, end_ns: int) -> int:
        """How many chunks a read of ``[start_ns, end_ns)`` has to decode (0 when recovered)."""
        if not self._reader:
            return 0
        return sum(1 for c in self._summary.chunk_indexes
                   if c.message_start_time < end_ns and c.message_end_time >= start_ns)

    def frame_times_ns(self) -> np.ndarray:
        """Log times of every frame, int64, read from the chunks' message indexes (no decoding)."""
        if self._recovered is not None:
            return self._frame_times_recovered()
        channel_id = next(c.id for c in self._channels.values() if c.topic == self.image_topic)
        times: list[int] = []
        for chunk in self._summary.chunk_indexes:
            offset = chunk.message_index_offsets.get(channel_id)
            if offset is None:
                continue
            self._stream.seek(offset)
            data = ReadDataStream(self._stream)
            data.read1()  # opcode
            data.read8()  # length
            times.extend(t for t, _ in MessageIndex.read(data).records)
        if not times and self.frame_count:
            # No message indexes in this file: fall back to reading the frames' chunks.
            times = [msg.log_time for _, _, msg in self._reader.iter_messages(topics=[self.image_topic])]
        return np.sort(np.asarray(times, dtype=np.int64))

    def _frame_times_recovered(self) -> np.ndarray:
        found = self._recovered
        ids = {c.id for c in found.channels.values() if c.topic == self.image_topic}
        return np.asarray([msg.log_time for msg in found.messages if msg.channel_id in ids], np.int64)

    # -- cutting --------------------------------------------------------------------------

    def cut(
        self,
        *,
        seconds: float | None = None,
        ranges: Iterable[tuple[float, float]] | None = None,
    ) -> list[ClipInfo]:
        """Clips cut from the file, for files without (or beside) clip metadata.

        Parameters
        ----------
        seconds : float, optional
            Cut every clip (a file without clip records is one clip ``all``) into
            consecutive pieces of this length, named ``<clip>/000``, ``<clip>/001``…
            A remainder shorter than ``seconds``, and a piece without frames (inside a
            pause), are dropped.
        ranges : iterable of (start_s, end_s), optional
            Time ranges in seconds from the file's first message, named
            ``range/000``… in the order given.

        Returns
        -------
        list of ClipInfo
            Pass any of them to :meth:`clip`.
        """
        if (seconds is None) == (ranges is None):
            raise ValueError("give exactly one of seconds= or ranges=")
        times = self.frame_times_ns()
        if seconds is not None:
            if not (math.isfinite(seconds) and seconds > 0):
                raise DatasetError(f"{self.path}: clip length must be a positive number of seconds, got {seconds}")
            period = float(np.median(np.diff(times))) / 1e9 if len(times) > 1 else 0.0
            if seconds < 2 * period:  # a piece must hold two frames (and a hang otherwise: 1e-9 s pieces)
                raise DatasetError(f"{self.path}: clips of {seconds:g} s would hold less than two frames; "
                                   f"frames come every {period:.3g} s, so use at least {2 * period:.3g} s")
            step = round(seconds * 1e9)
            pieces = []
            for clip in self.clips:
                first = bisect_left(times, clip.start_ns)
                if first >= len(times) or times[first] >= clip.end_ns:
                    continue
                t0 = int(times[first])
                for k in range(int((clip.end_ns - t0) // step)):
                    start, end = t0 + k * step, t0 + (k + 1) * step
                    piece = self._info(f"{clip.name}/{k:03d}", start, end, times)
                    if piece.frames:  # a piece inside a pause in the recording holds nothing
                        pieces.append(piece)
            return pieces
        pieces = []
        for k, (start_s, end_s) in enumerate(ranges):  # type: ignore[arg-type]
            if not end_s > start_s:
                raise DatasetError(f"{self.path}: range {k} ends ({end_s} s) before it starts ({start_s} s)")
            start = self.start_ns + round(start_s * 1e9)
            end = self.start_ns + round(end_s * 1e9)
            info = self._info(f"range/{k:03d}", start, end, times)
            if info.frames == 0:
                raise DatasetError(
                    f"{self.path}: range {start_s}-{end_s} s holds no frame (the file lasts {self.duration_s:.2f} s)")
            pieces.append(info)
        return pieces

    @staticmethod
    def _info(name: str, start: int, end: int, times: np.ndarray) -> ClipInfo:
        frames = int(bisect_left(times, end) - bisect_left(times, start))
        return ClipInfo(name, start, end, frames)

    # -- reading --------------------------------------------------------------------------

    def _raw_messages(self, topics: Sequence[str], start_ns: int, end_ns: int) -> Iterator[tuple[str, int, Message, Schema | None, Channel]]:
        """Undecoded messages of ``topics`` in ``[start_ns, end_ns)``, in log-time order."""
        if self._reader is not None:
            for schema, channel, message in self._reader.iter_messages(
                topics=list(topics), starting_at=max(start_ns, 0), ending_before=end_ns
            ):
                yield channel.topic, message.log_time, message, schema, channel
            return
        found = self._recovered
        lo = bisect_left(self._recovered_times, start_ns)
        hi = bisect_left(self._recovered_times, end_ns)
        wanted = set(topics)
        for msg in found.messages[lo:hi]:
            channel = found.channels[msg.channel_id]
            if channel.topic in wanted:
                yield channel.topic, msg.log_time, msg, found.schemas.get(channel.schema_id), channel

    def raw_channels(self) -> list[tuple[Channel, Schema | None]]:
        """Every channel of the file with its schema (``mcap`` records), by channel id."""
        return [(channel, self._schemas.get(channel.schema_id)) for _, channel in sorted(self._channels.items())]

    def raw_messages(self) -> Iterator[tuple[Channel, Message]]:
        """Every message of every topic, undecoded (``mcap`` records), in log-time order.

        For exports that copy messages as they are. Reads the whole file, chunk by chunk.

        Raises
        ------
        DatasetError
            A chunk cannot be read (the file is damaged).
        """
        try:
            for _, _, message, _, channel in self._raw_messages(list(self.topics), 0, 2**63 - 1):
                yield channel, message
        except _DAMAGE as error:
            raise DatasetError(f"{self.path}: the messages cannot be read, the file is damaged "
                               f"({type(error).__name__}: {error})") from None

    def _decode(self, message: Message, schema: Schema | None, channel: Channel):
        decode = self._decoders.decoder_for(channel.message_encoding, schema)
        if decode is None:
            raise DatasetError(f"{self.path}: topic {channel.topic!r} is not CDR with a ros2msg schema")
        return decode(message.data)

    def _messages(self, topics: Sequence[str], start_ns: int, end_ns: int) -> Iterator[tuple[str, int, object]]:
        """(topic, log_time, decoded message) in log-time order within ``[start_ns, end_ns)``."""
        for topic, t, message, schema, channel in self._raw_messages(topics, start_ns, end_ns):
            yield topic, t, self._decode(message, schema, channel)

    def commands(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every recorded command: log times (int64 ns), forward (m/s), yaw (rad/s).

        One pass over the chunks holding the command topic (for statistics; use
        :meth:`clip` for commands aligned to frames).
        """
        if self.cmd_topic is None:
            return np.zeros(0, np.int64), np.zeros(0), np.zeros(0)
        stamps, values = [], []
        try:
            for _, t, msg in self._messages([self.cmd_topic], 0, 2**63 - 1):
                stamps.append(t)
                values.append(self._value(self.cmd_topic, msg, None))
        except _DAMAGE as error:
            raise DatasetError(f"{self.path}: the commands cannot be read, the file is damaged "
                               f"({type(error).__name__}: {error})") from None
        table = np.asarray(values, np.float64).reshape(-1, 2)
        return np.asarray(stamps, np.int64), table[:, 0], table[:, 1]

    @property
    def camera(self) -> Camera | None:
        """The camera the dataset record keeps, else from the first CameraInfo message (read once,
        lazily), or None."""
        if not self._camera_known:
            self._camera_known = True
            if self.camera_info_topic is not None:
                for _, _, msg in self._messages([self.camera_info_topic], 0, 2**63 - 1):
                    if msg.width and msg.height and msg.k[0] > 0:
                        self._camera = Camera.from_k(msg.width, msg.height, msg.k)
                    break
        return self._camera

    def clip(self, which: str | ClipInfo, *, size: tuple[int, int] | None = None) -> Clip:
        """Read one clip: its frames and the commands, poses and goals aligned to them.

        Parameters
        ----------
        which : str or ClipInfo
            A clip name from :attr:`clips`, or a piece from :meth:`cut`.
        size : (width, height), optional
            Resize frames (``cv2.INTER_AREA``); the camera is resized with them.

        Raises
        ------
        DatasetError
            Unknown clip name, or an image that cannot be decoded.
        """
        info = self._clip_info(which)
        try:
            series = self._read_range(info)
        except _DAMAGE as error:
            raise DatasetError(f"{self.path}: clip {info.name!r} cannot be read, the file is damaged "
                               f"({type(error).__name__}: {error})") from None
        frames, stamps = series.pop(self.image_topic)
        if not len(stamps):
            raise DatasetError(f"{self.path}: clip {info.name!r} holds no frame")
        cams = {f.shape for f in frames}
        if len(cams) > 1:
            raise DatasetError(f"{self.path}: clip {info.name!r} mixes image sizes {sorted(cams)}")
        height, width = frames[0].shape
        camera = self.camera
        if camera is None or (camera.width, camera.height) != (width, height):
            if camera is not None:
                camera = camera.resized(width, height)
            else:
                camera = Camera.from_hfov(width, height, 60.0)
                self._warn(f"{self.path}: no CameraInfo; assuming a 60 degree horizontal field of view")
        stack = np.stack(frames)
        if size is not None and tuple(size) != (width, height):
            stack = _resize(stack, size)
            camera = camera.resized(*size)
        stamps_arr = np.asarray(stamps, np.int64)
        forward, yaw = self._aligned_commands(series, stamps_arr)
        return Clip(
            name=info.name,
            frames=stack,
            stamps_ns=stamps_arr,
            forward_cmps=mps_to_cmps(forward),
            yaw_degps=radps_to_degps(yaw),
            camera=camera,
            pose=_aligned(series.get(self.odom_topic), stamps_arr, 3) if self.odom_topic else None,
            goal=_aligned(series.get(self.goal_topic), stamps_arr, 2) if self.goal_topic else None,
        )

    def _clip_info(self, which: str | ClipInfo) -> ClipInfo:
        if isinstance(which, ClipInfo):
            return which
        info = self._clips.get(which)
        if info is None:
            names = ", ".join(list(self._clips)[:10]) + (" ..." if len(self._clips) > 10 else "")
            raise DatasetError(f"{self.path}: no clip named {which!r}; clips are {names}")
        return info

    def _read_range(self, info: ClipInfo) -> dict[str, tuple[list, list]]:
        """Decode the clip's range, and the state (command, pose, goal) holding at its start.

        One pass starts at the first chunk the clip overlaps, so the last command
        before the first frame is usually found in a chunk that is decoded anyway;
        only when it is not does a look back read earlier chunks.
        """
        state_topics = [t for t in (self.cmd_topic, self.odom_topic, self.goal_topic) if t]
        series: dict[str, tuple[list, list]] = {t: ([], []) for t in [self.image_topic, *state_topics]}
        for topic, t, message, schema, channel in self._raw_messages(
                list(series), self._chunk_start(info), info.end_ns):
            if topic == self.image_topic and t < info.start_ns:
                continue  # an earlier frame in the same chunk: not decoded
            values, stamps = series[topic]
            if topic != self.image_topic and t < info.start_ns and stamps:
                values.pop(), stamps.pop()  # keep only the latest state before the clip
            values.append(self._value(topic, self._decode(message, schema, channel), info))
            stamps.append(t)
        first = series[self.image_topic][1][0] if series[self.image_topic][1] else info.start_ns
        for topic in state_topics:
            values, stamps = series[topic]
            if stamps and stamps[0] <= first:
                continue
            earliest = self._chunk_start(info)
            for back in _LOOKBACK_S:
                since = int(earliest - back * 1e9) if math.isfinite(back) else 0
                found = [(t, msg) for _, t, msg in self._messages([topic], since, earliest)]
                if found:
                    t, msg = found[-1]
                    values.insert(0, self._value(topic, msg, info))
                    stamps.insert(0, t)
                    break
                if since <= self.start_ns:
                    break
        return series

    def _chunk_start(self, info: ClipInfo) -> int:
        """Log time of the first message in the chunks that overlap the clip."""
        if self._reader is None:
            return max(info.start_ns - 1_000_000_000, 0)
        starts = [c.message_start_time for c in self._summary.chunk_indexes
                  if c.message_start_time < info.end_ns and c.message_end_time >= info.start_ns]
        return min([info.start_ns, *starts])

    def _value(self, topic: str, msg, info: ClipInfo | None):
        if topic == self.image_topic:
            try:
                return m.image_to_gray(msg, self.topics[topic].datatype)
            except ValueError as bad:
                where = f"clip {info.name!r}: " if info else ""
                raise DatasetError(f"{self.path}: {where}{bad}") from None
        if topic == self.cmd_topic:
            twist = msg.twist if self.topics[topic].datatype == m.TWIST_STAMPED else msg
            return (twist.linear.x, twist.angular.z)
        if topic == self.odom_topic:
            p, q = msg.pose.pose.position, msg.pose.pose.orientation
            return (p.x, p.y, m.yaw_from_quaternion(q.x, q.y, q.z, q.w))
        return (msg.point.x, msg.point.y)

    def _aligned_commands(self, series, stamps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.cmd_topic is None:
            return np.zeros(len(stamps)), np.zeros(len(stamps))
        aligned = _aligned(series[self.cmd_topic], stamps, 2, missing=0.0)
        return aligned[:, 0], aligned[:, 1]

    # -- life cycle -----------------------------------------------------------------------

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"Dataset({str(self.path)!r}, {len(self._clips)} clips, {self.frame_count} frames)"


def _mapping_from_json(text: str | None, warn, path) -> dict | None:
    """The importer's command mapping (JSON object), or None (absent or malformed, warned)."""
    if text is None:
        return None
    try:
        mapping = json.loads(text)
    except json.JSONDecodeError:
        mapping = None
    if not isinstance(mapping, dict):
        warn(f"{path}: the dataset's command mapping is malformed; it is ignored")
        return None
    return mapping


def _camera_from_json(text: str | None) -> Camera | None:
    """The camera kept in the dataset record; None (then CameraInfo is read) when absent or bad."""
    if not text:
        return None
    try:
        return Camera.from_dict(json.loads(text))
    except (ValueError, KeyError, TypeError):
        return None


def _ros2_name(name: str) -> str:
    """``pkg/Type`` (ROS 1 style schema names) -> ``pkg/msg/Type``."""
    parts = name.split("/")
    return f"{parts[0]}/msg/{parts[1]}" if len(parts) == 2 else name


def _aligned(series: tuple[list, list] | None, stamps: np.ndarray, width: int,
             missing: float = math.nan) -> np.ndarray:
    """Per frame, the last value at or before its stamp; ``missing`` before the first."""
    out = np.full((len(stamps), width), missing)
    if series is None or not series[1]:
        return out
    values = np.asarray(series[0], np.float64).reshape(-1, width)
    times = np.asarray(series[1], np.int64)
    index = np.searchsorted(times, stamps, side="right") - 1
    ok = index >= 0
    out[ok] = values[index[ok]]
    return out


def _resize(stack: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    width, height = int(size[0]), int(size[1])
    if width < 1 or height < 1:
        raise DatasetError(f"resize target must be positive, got {width}x{height}")
    out = np.empty((len(stack), height, width), np.uint8)
    for i, frame in enumerate(stack):
        out[i] = cv2.resize(frame, (width, height), interpolation=cv2.INTER_AREA)
    return out
