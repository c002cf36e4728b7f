"""Import a video and a command log (CSV) into a dataset (``imitgp record --from-video``).

The CSV has a header line and three columns (more are ignored)::

    time_s,forward_mps,yaw_radps
    0.00,0.30,0.00
    0.10,0.30,0.12

``time_s`` is seconds from the video's first frame, strictly increasing;
``forward_mps`` is m/s and ``yaw_radps`` rad/s, left positive (ROS REP 103).
Frame *k* is stamped ``k / fps`` (the container's frame rate, or ``fps=``). Frames
are turned to gray and resized; commands must cover the video to within
:data:`~imitgp.data.importers._common.COVERAGE_TOLERANCE_S`.
"""

from __future__ import annotations

import csv
import math
import os
import warnings

from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from imitgp.data.camera import Camera
from imitgp.data.importers._common import (
    DEFAULT_SIZE,
    ClipPlan,
    ImportSummary,
    fit_frame,
    to_gray,
    write_dataset,
)
from imitgp.errors import ImportSourceError

__all__ = ["CSV_COLUMNS", "DEFAULT_PLAN", "DEFAULT_VIDEO_HFOV_DEG", "import_video", "open_video", "read_commands_csv",
           "video_frames"]

DEFAULT_VIDEO_HFOV_DEG = 60.0  # a typical webcam or phone camera; say --hfov for yours
DEFAULT_PLAN = ClipPlan()  # one clip per continuous recording (frozen: a safe shared default)

CSV_COLUMNS = ("time_s", "forward_mps", "yaw_radps")


def read_commands_csv(path: str | os.PathLike) -> list[tuple[int, float, float]]:
    """Read a command log: ``[(t_ns, forward_mps, yaw_radps), ...]``.

    Raises
    ------
    ImportSourceError
        Missing file, wrong header, a bad number, or times that do not increase;
        the message names the file and line.
    """
    path = Path(path)
    if not path.is_file():
        raise ImportSourceError(f"{path}: no such command file")
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            commands = _read_rows(path, csv.reader(f))
    except UnicodeDecodeError as error:
        raise ImportSourceError(f"{path}: not a text file (UTF-8 expected; byte {error.start} is not)") from None
    if not commands:
        raise ImportSourceError(f"{path}: the command file has a header but no rows")
    return commands


# Beyond these, a value is a unit mistake (mm/s, deg/s...), not a robot's command.
MAX_FORWARD_MPS = 100.0
MAX_YAW_RADPS = 100.0


def _read_rows(path: Path, rows) -> list[tuple[int, float, float]]:
    header = next(rows, None)
    if header is None:
        raise ImportSourceError(f"{path}: the command file is empty")
    names = [h.strip() for h in header]
    twice = sorted({n for n in names if names.count(n) > 1 and n})
    if twice:
        raise ImportSourceError(f"{path}: line 1: column {twice[0]} appears twice in the header")
    missing = [c for c in CSV_COLUMNS if c not in names]
    if missing:
        raise ImportSourceError(
            f"{path}: line 1: header {','.join(names)!r} lacks {', '.join(missing)}; "
            f"expected columns {','.join(CSV_COLUMNS)}")
    where = [names.index(c) for c in CSV_COLUMNS]
    commands: list[tuple[int, float, float]] = []
    for line, row in enumerate(rows, start=2):
        if not row or all(not cell.strip() for cell in row):
            continue
        if len(row) > len(names):
            raise ImportSourceError(f"{path}: line {line}: {len(row)} fields, but the header names {len(names)}")
        try:
            values = [float(row[i]) for i in where]
        except (ValueError, IndexError):
            raise ImportSourceError(f"{path}: line {line}: expected 3 numbers, got {row!r}") from None
        for column, value, bound in zip(CSV_COLUMNS, values, (math.inf, MAX_FORWARD_MPS, MAX_YAW_RADPS)):
            if not math.isfinite(value):
                raise ImportSourceError(f"{path}: line {line}: {column} must be a finite number, got {value}")
            if abs(value) > bound:
                raise ImportSourceError(f"{path}: line {line}: {column} {value:g} is not a plausible command "
                                        f"(|{column}| <= {bound:g}; SI units: m/s and rad/s)")
        t, forward, yaw = values
        if t < 0:
            raise ImportSourceError(f"{path}: line {line}: time {t} s is negative")
        t_ns = int(round(t * 1e9))
        if commands and t_ns <= commands[-1][0]:
            raise ImportSourceError(
                f"{path}: line {line}: time {t} s goes backwards (previous {commands[-1][0] / 1e9} s)")
        commands.append((t_ns, forward, yaw))
    return commands


def open_video(path: Path, fps: float | None) -> tuple[cv2.VideoCapture, float, int]:
    """Open a video: (capture, frame rate, frame count as stated by the container)."""
    path = Path(path)
    if not path.is_file():
        raise ImportSourceError(f"{path}: no such video file")
    capture = cv2.VideoCapture(str(path))
    if not capture.isOpened():
        raise ImportSourceError(f"{path}: cannot be opened as a video")
    rate = fps if fps is not None else capture.get(cv2.CAP_PROP_FPS)
    if not (rate and math.isfinite(rate) and rate > 0):
        capture.release()
        raise ImportSourceError(f"{path}: the video states no frame rate; give it with --fps")
    return capture, float(rate), int(capture.get(cv2.CAP_PROP_FRAME_COUNT) or 0)


def video_frames(capture: cv2.VideoCapture, path: Path, fps: float,
                 size: tuple[int, int] | None) -> Iterator[tuple[int, np.ndarray]]:
    """``(t_ns, gray uint8 frame)`` at ``size``; frame k at k / fps. Releases the capture.

    Warns when fewer frames decode than the container announces (a damaged or cut file).
    """
    announced = int(capture.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
    index = 0
    try:
        while True:
            ok, image = capture.read()
            if not ok:
                break
            yield int(round(index * 1e9 / fps)), fit_frame(to_gray(image, order="bgr"), size)
            index += 1
    finally:
        capture.release()
    if index == 0:
        raise ImportSourceError(f"{path}: no frame could be decoded from the video")
    if announced and index < announced - 1:  # containers may count one frame more
        warnings.warn(f"{path}: decoded {index} of the {announced} frames the container announces; "
                      "the rest are damaged or missing", stacklevel=2)


def import_video(
    video: str | os.PathLike,
    commands: str | os.PathLike,
    output: str | os.PathLike,
    *,
    hfov_deg: float = DEFAULT_VIDEO_HFOV_DEG,
    size: tuple[int, int] | None = DEFAULT_SIZE,
    fps: float | None = None,
    plan: ClipPlan = DEFAULT_PLAN,
    image_format: str = "raw",
    progress=None,
) -> ImportSummary:
    """Import a video and its command CSV into a dataset file.

    Parameters
    ----------
    video : path-like
        Any video OpenCV's FFmpeg backend reads (mp4, avi, mkv...).
    commands : path-like
        The command log (see the module docstring for its columns).
    output : path-like
        The dataset to write (``.mcap``).
    hfov_deg : float
        Horizontal field of view of the camera, degrees (gives the intrinsics).
    size : (width, height) or None
        Frame size in the dataset; None keeps the video's.
    fps : float, optional
        Frame rate, when the container's is missing or wrong.
    plan : ClipPlan
        How to cut clips (default: the whole video is one clip).

    Returns
    -------
    ImportSummary
    """
    video, commands_path = Path(video), Path(commands)
    command_list = read_commands_csv(commands_path)
    capture, rate, announced = open_video(video, fps)
    span_s = (command_list[-1][0] - command_list[0][0]) / 1e9
    duration_s = announced / rate if announced else 0.0
    if duration_s and span_s > 10 * duration_s + 10:
        capture.release()
        raise ImportSourceError(f"{commands_path}: the commands span {span_s:.0f} s but {video.name} lasts "
                                f"{duration_s:.1f} s; are the times in milliseconds? (time_s is in seconds)")
    native = (int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)), int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT)))
    try:
        # The lens is square-pixelled at the video's size; resizing may change the aspect.
        camera = Camera.from_hfov(*native, hfov_deg)
        if size is not None:
            camera = camera.resized(*size)
    except ValueError as bad:
        capture.release()
        raise ImportSourceError(f"{video}: {bad}") from None
    return write_dataset(
        output,
        camera=camera,
        source=f"video {video.name} + commands {commands_path.name}",
        frames=video_frames(capture, video, rate, size),
        commands=command_list,
        plan=plan,
        image_format=image_format,
        progress=progress,
        check_commands=f"{commands_path} (for {video})",
    )
