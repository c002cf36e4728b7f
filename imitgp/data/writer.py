"""Writing imitgp datasets: MCAP files of ROS 2 messages with named clips.

Every importer and the simulator's recorder write through :class:`DatasetWriter`,
so every source yields the same format (see :mod:`imitgp.data.format`). Values
handed in are SI (m, m/s, rad/s, ns) as in ROS; the writer converts nothing.
"""

from __future__ import annotations

import bisect
import contextlib
import json
import os
from pathlib import Path
from typing import Literal, Self

import cv2
import numpy as np
from mcap.writer import CompressionType
from mcap_ros2.writer import Writer

from imitgp import __version__
from imitgp.data import messages as m
from imitgp.data.camera import Camera
from imitgp.data.format import (
    CLIP_INDEX_RECORD,
    DATASET_RECORD,
    FORMAT_NAME,
    FORMAT_VERSION,
    ClipInfo,
    clip_record_name,
)

__all__ = ["DatasetWriter"]

_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}


class DatasetWriter:
    """Write frames, commands, odometry, goals and clips into an imitgp MCAP file.

    Parameters
    ----------
    path : path-like
        Output file; written to ``path + '.part'`` and renamed on :meth:`close`, so an
        interrupted import never leaves a file that looks complete.
    camera : Camera
        Intrinsics of the images that will be added (all frames share its size).
    source : str
        Where the data comes from (kept in the ``imitgp/dataset`` record).
    mapping : dict, optional
        How the source's controls were turned into ``/cmd_vel`` (e.g. a tub's
        steering to yaw rate), kept as JSON in the ``imitgp/dataset`` record.
    image_format : {'raw', 'png'}
        ``raw``: mono8 ``sensor_msgs/msg/Image`` on ``/camera/image_raw`` (default;
        fast to read). ``png``: ``CompressedImage`` on ``/camera/image_raw/compressed``.
    compression : {'zstd', 'lz4', 'none'}
        Chunk compression.
    chunk_size : int
        Target chunk size in bytes; a clip read decodes only the chunks it overlaps.

    Examples
    --------
    >>> with DatasetWriter("run.mcap", camera=Camera.from_hfov(320, 160, 100), source="demo") as w:
    ...     w.add_command(0, 0.3, 0.0)
    ...     w.add_frame(0, np.zeros((160, 320), np.uint8))
    ...     w.add_clip("c0", 0, 100_000_000)
    """

    def __init__(
        self,
        path: str | os.PathLike,
        *,
        camera: Camera,
        source: str,
        image_format: Literal["raw", "png"] = "raw",
        compression: Literal["zstd", "lz4", "none"] = "zstd",
        chunk_size: int = 1 << 20,
        mapping: dict | None = None,
    ) -> None:
        if image_format not in ("raw", "png"):
            raise ValueError(f"image_format must be 'raw' or 'png', got {image_format!r}")
        if compression not in _COMPRESSION:
            raise ValueError(f"compression must be one of {sorted(_COMPRESSION)}, got {compression!r}")
        self.path = Path(path)
        self.camera = camera
        self.image_format = image_format
        self._partial = self.path.with_name(self.path.name + ".part")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self._partial, "wb")  # noqa: SIM115 - open until close() or abort()
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=_COMPRESSION[compression])
        self._schemas: dict[str, object] = {}
        self._sequence: dict[str, int] = {}
        self._frame_times: list[int] = []
        self._clips: dict[str, ClipInfo] = {}
        self._camera_info_written = False
        self._closed = False
        self._writer.add_metadata(
            DATASET_RECORD,
            {
                "format": FORMAT_NAME,
                "format_version": str(FORMAT_VERSION),
                "created_by": f"imitgp {__version__}",
                "source": source,
                "camera": json.dumps(camera.to_dict()),
                **({"mapping": json.dumps(mapping, sort_keys=True)} if mapping else {}),
            },
        )

    # -- messages -------------------------------------------------------------------------

    def _write(self, topic: str, datatype: str, message: dict, t_ns: int) -> None:
        if not 0 <= t_ns < 2**63:
            raise ValueError(f"log time must be a non-negative ns count, got {t_ns} on {topic}")
        schema = self._schemas.get(datatype)
        if schema is None:
            schema = self._writer.register_msgdef(datatype, m.msgdef(datatype))
            self._schemas[datatype] = schema
        sequence = self._sequence.get(topic, 0)
        self._sequence[topic] = sequence + 1
        self._writer.write_message(topic, schema, message, log_time=int(t_ns), publish_time=int(t_ns),
                                   sequence=sequence)

    def _write_camera_info(self, t_ns: int) -> None:
        cam = self.camera
        self._write(
            m.CAMERA_INFO_TOPIC,
            m.CAMERA_INFO,
            {
                "header": m.header(t_ns, "camera"),
                "height": cam.height,
                "width": cam.width,
                "distortion_model": "plumb_bob",
                "d": [0.0] * 5,
                "k": cam.k.ravel().tolist(),
                "r": np.eye(3).ravel().tolist(),
                "p": np.hstack([cam.k, np.zeros((3, 1))]).ravel().tolist(),
                "binning_x": 0,
                "binning_y": 0,
                "roi": {"x_offset": 0, "y_offset": 0, "height": 0, "width": 0, "do_rectify": False},
            },
            t_ns,
        )
        self._camera_info_written = True

    def add_frame(self, t_ns: int, image: np.ndarray) -> None:
        """Add one gray image ``uint8[H, W]`` of the camera's size at log time ``t_ns``."""
        image = np.asarray(image)
        if image.dtype != np.uint8 or image.shape != (self.camera.height, self.camera.width):
            raise ValueError(
                f"frame must be uint8[{self.camera.height}, {self.camera.width}], "
                f"got {image.dtype}{list(image.shape)}"
            )
        if not self._camera_info_written:
            self._write_camera_info(t_ns)
        if self.image_format == "raw":
            self._write(
                m.IMAGE_TOPIC,
                m.IMAGE,
                {
                    "header": m.header(t_ns, "camera"),
                    "height": image.shape[0],
                    "width": image.shape[1],
                    "encoding": "mono8",
                    "is_bigendian": 0,
                    "step": image.shape[1],
                    "data": np.ascontiguousarray(image).tobytes(),
                },
                t_ns,
            )
        else:
            ok, png = cv2.imencode(".png", image)
            if not ok:  # pragma: no cover - cv2 encodes any uint8 image
                raise RuntimeError("PNG encoding failed")
            self._write(
                m.COMPRESSED_IMAGE_TOPIC,
                m.COMPRESSED_IMAGE,
                {"header": m.header(t_ns, "camera"), "format": "png", "data": png.tobytes()},
                t_ns,
            )
        bisect.insort(self._frame_times, int(t_ns))

    def add_command(self, t_ns: int, forward_mps: float, yaw_radps: float) -> None:
        """Add a velocity command (``/cmd_vel`` Twist): forward m/s, yaw rad/s (left +)."""
        self._write(
            m.CMD_TOPIC,
            m.TWIST,
            {
                "linear": {"x": float(forward_mps), "y": 0.0, "z": 0.0},
                "angular": {"x": 0.0, "y": 0.0, "z": float(yaw_radps)},
            },
            t_ns,
        )

    def add_odometry(self, t_ns: int, x: float, y: float, yaw: float, vx: float = 0.0,
                     wz: float = 0.0) -> None:
        """Add a pose (``/odom``): position m, heading rad (CCW +), body speeds m/s, rad/s."""
        self._write(
            m.ODOM_TOPIC,
            m.ODOMETRY,
            {
                "header": m.header(t_ns, "odom"),
                "child_frame_id": "base_link",
                "pose": {
                    "pose": {"position": {"x": float(x), "y": float(y), "z": 0.0},
                             "orientation": m.quaternion_from_yaw(float(yaw))},
                    "covariance": [0.0] * 36,
                },
                "twist": {
                    "twist": {"linear": {"x": float(vx), "y": 0.0, "z": 0.0},
                              "angular": {"x": 0.0, "y": 0.0, "z": float(wz)}},
                    "covariance": [0.0] * 36,
                },
            },
            t_ns,
        )

    def add_goal(self, t_ns: int, x: float, y: float) -> None:
        """Add the target point (``/goal`` PointStamped) in the odometry frame, m."""
        self._write(
            m.GOAL_TOPIC,
            m.POINT_STAMPED,
            {"header": m.header(t_ns, "odom"), "point": {"x": float(x), "y": float(y), "z": 0.0}},
            t_ns,
        )

    # -- clips ----------------------------------------------------------------------------

    def add_clip(self, name: str, start_ns: int, end_ns: int) -> ClipInfo:
        """Name the half-open range ``[start_ns, end_ns)``; call after its frames are added."""
        if not name or name in self._clips:
            raise ValueError(f"clip name {name!r} is empty or already used")
        if end_ns <= start_ns:
            raise ValueError(f"clip {name!r} ends ({end_ns}) before it starts ({start_ns})")
        frames = bisect.bisect_left(self._frame_times, end_ns) - bisect.bisect_left(
            self._frame_times, start_ns
        )
        clip = ClipInfo(name, int(start_ns), int(end_ns), frames)
        self._writer.add_metadata(clip_record_name(name), clip.to_metadata())
        self._clips[name] = clip
        return clip

    @property
    def clips(self) -> list[ClipInfo]:
        """Clips named so far."""
        return list(self._clips.values())

    @property
    def frame_count(self) -> int:
        return len(self._frame_times)

    # -- life cycle -----------------------------------------------------------------------

    def close(self) -> None:
        """Write the summary and move the file into place."""
        if self._closed:
            return
        try:
            index = [clip.to_metadata() for clip in self._clips.values()]
            self._writer.add_metadata(CLIP_INDEX_RECORD, {"clips": json.dumps(index)})
            self._writer.finish()
            self._file.flush()
            os.fsync(self._file.fileno())
            self._file.close()
            os.replace(self._partial, self.path)
        except BaseException:  # a full disk at the very end: nothing half written stays
            self.abort()
            raise
        self._closed = True

    def abort(self) -> None:
        """Drop what was written (after an import error, a full disk, an interrupt): no
        partial file stays behind, whatever closing the file says."""
        if self._closed and not self._partial.exists():
            return
        with contextlib.suppress(OSError):  # closing flushes, and a full disk refuses that too
            self._file.close()
        self._partial.unlink(missing_ok=True)
        self._closed = True

    def __enter__(self) -> Self:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()
