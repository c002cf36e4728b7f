"""Exporting a clip to files other tools open: a video and a command CSV.

The CSV has the import format of :mod:`imitgp.data.importers.video`, so
``datasets export`` then ``record --from-video`` gives the clip back.
"""

from __future__ import annotations

import os
from pathlib import Path

import cv2

from imitgp.data.reader import Clip
from imitgp.data.units import cmps_to_mps, degps_to_radps
from imitgp.errors import DatasetError

__all__ = ["write_clip_csv", "write_clip_video"]

_FOURCC = {".avi": "MJPG", ".mp4": "mp4v", ".mkv": "FFV1"}


def write_clip_video(clip: Clip, path: str | os.PathLike) -> Path:
    """Write the clip's frames as a video (.avi MJPG, .mp4 mp4v, .mkv lossless FFV1)."""
    path = Path(path)
    fourcc = _FOURCC.get(path.suffix.lower())
    if fourcc is None:
        raise DatasetError(f"{path}: video type not supported; use one of {', '.join(_FOURCC)}")
    dt = clip.dt_s
    fps = float(1.0 / dt.mean()) if len(dt) and dt.mean() > 0 else 10.0
    height, width = clip.frames.shape[1:]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), fps, (width, height), isColor=False)
    if not writer.isOpened():
        raise DatasetError(f"{path}: OpenCV cannot write this video")
    for frame in clip.frames:
        writer.write(frame)
    writer.release()
    return path


def write_clip_csv(clip: Clip, path: str | os.PathLike) -> Path:
    """Write the clip's per-frame commands as ``time_s,forward_mps,yaw_radps`` (SI)."""
    path = Path(path)
    forward, yaw = cmps_to_mps(clip.forward_cmps), degps_to_radps(clip.yaw_degps)
    with open(path, "w", encoding="utf-8") as f:
        f.write("time_s,forward_mps,yaw_radps\n")
        f.writelines(f"{t:.6f},{v:.9g},{w:.9g}\n" for t, v, w in zip(clip.times_s, forward, yaw))
    return path
