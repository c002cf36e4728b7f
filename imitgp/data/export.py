"""Exporting a clip to files other tools open: a video and a command CSV.

The CSV has the import format of :mod:`imitgp.data.importers.video`, so
``datasets export`` then ``record --from-video`` gives the clip back.
"""

from __future__ import annotations

import os
from pathlib import Path

import cv2

from imitgp._files import atomic_write, atomic_write_with
from imitgp.data.reader import Clip
from imitgp.data.units import cmps_to_mps, degps_to_radps
from imitgp.errors import DatasetError, OutputError

__all__ = ["video_fourcc", "write_clip_csv", "write_clip_video"]

_FOURCC = {".avi": "MJPG", ".mp4": "mp4v", ".mkv": "FFV1"}


def video_fourcc(path: str | os.PathLike) -> str:
    """The codec for a video file name; DatasetError for a container imitgp does not write."""
    fourcc = _FOURCC.get(Path(path).suffix.lower())
    if fourcc is None:
        raise DatasetError(f"{path}: video type not supported; use one of {', '.join(_FOURCC)}")
    return fourcc


def write_clip_video(clip: Clip, path: str | os.PathLike) -> Path:
    """Write the clip's frames as a video (.avi MJPG, .mp4 mp4v, .mkv lossless FFV1).

    Written under a temporary name, read back (every frame must decode: OpenCV's writer
    does not report a full disk), then renamed; nothing is left at ``path`` on failure.
    """
    path = Path(path)
    fourcc = video_fourcc(path)
    dt = clip.dt_s
    fps = float(1.0 / dt.mean()) if len(dt) and dt.mean() > 0 else 10.0
    height, width = clip.frames.shape[1:]

    def write(target: Path) -> None:
        writer = cv2.VideoWriter(str(target), cv2.VideoWriter_fourcc(*fourcc), fps, (width, height), isColor=False)
        if not writer.isOpened():
            raise DatasetError(f"{path}: OpenCV cannot write this video")
        for frame in clip.frames:
            writer.write(frame)
        writer.release()
        decoded = _count_frames(target)
        if decoded != len(clip.frames):
            raise OutputError(f"{path}: only {decoded} of {len(clip.frames)} frames could be written "
                              "(File too large or no space left on device?)")

    return atomic_write_with(path, write, keep_suffix=True)


def _count_frames(path: Path) -> int:
    capture = cv2.VideoCapture(str(path))
    count = 0
    try:
        while capture.grab():
            count += 1
    finally:
        capture.release()
    return count


def write_clip_csv(clip: Clip, path: str | os.PathLike) -> Path:
    """Write the clip's per-frame commands as ``time_s,forward_mps,yaw_radps`` (SI), atomically."""
    path = Path(path)
    forward, yaw = cmps_to_mps(clip.forward_cmps), degps_to_radps(clip.yaw_degps)
    with atomic_write(path) as f:
        f.write("time_s,forward_mps,yaw_radps\n")
        f.writelines(f"{t:.6f},{v:.9g},{w:.9g}\n" for t, v, w in zip(clip.times_s, forward, yaw))
    return path
