"""What every importer shares: frame preparation, clip planning, coverage checks, writing.

An importer turns its source into three things: a stream of ``(t_ns, gray image)``
frames, a list of ``(t_ns, forward_mps, yaw_radps)`` commands and a camera; this
module checks them, plans the clips and writes one standard dataset file.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from imitgp.data.camera import Camera
from imitgp.data.writer import DatasetWriter
from imitgp.errors import ImportSourceError

__all__ = [
    "COVERAGE_TOLERANCE_S",
    "DEFAULT_SIZE",
    "ClipPlan",
    "ImportSummary",
    "fit_frame",
    "parse_size",
    "plan_clips",
    "to_gray",
    "write_dataset",
]

DEFAULT_SIZE = (320, 160)
# Commands must start no later, and end no earlier, than this far from the frames.
COVERAGE_TOLERANCE_S = 0.5

Progress = Callable[[int], None]


@dataclass(frozen=True)
class ClipPlan:
    """How a recording is cut into clips.

    Attributes
    ----------
    seconds : float, optional
        Cut each segment into consecutive clips of this length (a shorter
        remainder is dropped).
    ranges : sequence of (start_s, end_s), optional
        Explicit clips, in seconds from the first frame.
    gap_s : float, optional
        A pause between consecutive frames longer than this starts a new segment.
    prefix : str
        Clip names are ``<prefix>000``, ``<prefix>001``...
    segments : bool
        Name clips after the continuous segment they belong to: a segment is
        ``<prefix>000``, and its pieces (with ``seconds``) ``<prefix>000/000``,
        ``<prefix>000/001``..., so a recipe can hold out whole segments (``seg-002/*``).
    """

    seconds: float | None = None
    ranges: Sequence[tuple[float, float]] | None = None
    gap_s: float | None = None
    prefix: str = "clip-"
    segments: bool = False


@dataclass(frozen=True)
class ImportSummary:
    """What an import wrote."""

    output: Path
    frames: int
    commands: int
    clips: int
    duration_s: float
    camera: Camera


def parse_size(text: str) -> tuple[int, int]:
    """``'320x160'`` -> (320, 160); ImportSourceError when malformed."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ImportSourceError(f"size {text!r} is not WIDTHxHEIGHT, e.g. 320x160") from None
    if w < 1 or h < 1:
        raise ImportSourceError(f"size {text!r} must be positive")
    return w, h


def to_gray(image: np.ndarray, *, order: str = "bgr") -> np.ndarray:
    """Any 8-bit image (gray, BGR/RGB, with alpha) -> ``uint8[H, W]``."""
    if image.ndim == 2:
        return image
    if image.ndim == 3 and image.shape[2] == 1:
        return image[:, :, 0]
    code = {
        ("bgr", 3): cv2.COLOR_BGR2GRAY,
        ("rgb", 3): cv2.COLOR_RGB2GRAY,
        ("bgr", 4): cv2.COLOR_BGRA2GRAY,
        ("rgb", 4): cv2.COLOR_RGBA2GRAY,
    }[(order, image.shape[2])]
    return cv2.cvtColor(image, code)


def fit_frame(gray: np.ndarray, size: tuple[int, int] | None) -> np.ndarray:
    """Resize a gray frame to ``size`` (width, height) with area averaging; None keeps it."""
    if size is None or (gray.shape[1], gray.shape[0]) == tuple(size):
        return np.ascontiguousarray(gray)
    return cv2.resize(gray, tuple(size), interpolation=cv2.INTER_AREA)


def _segments(times: np.ndarray, gap_s: float | None) -> list[tuple[int, int]]:
    """Index ranges [i, j) of frames with no pause longer than ``gap_s`` inside."""
    if gap_s is None or len(times) < 2:
        return [(0, len(times))]
    breaks = np.flatnonzero(np.diff(times) > gap_s * 1e9) + 1
    edges = [0, *breaks.tolist(), len(times)]
    return list(zip(edges[:-1], edges[1:]))


def plan_clips(times: np.ndarray, plan: ClipPlan, *, commanded_from: int | None = None) -> list[tuple[str, int, int]]:
    """Clips as ``(name, start_ns, end_ns)`` over the frames at ``times`` (int64 ns).

    Frames before ``commanded_from`` (the first command) are left out of clips: no
    command was given yet when they were seen.
    """
    times = np.asarray(times, np.int64)
    first_frame = int(times[0]) if len(times) else 0  # ranges count from here
    if commanded_from is not None:
        times = times[times >= commanded_from]
    if not len(times):
        return []
    period = int(np.median(np.diff(times))) if len(times) > 1 else 100_000_000
    clips: list[tuple[int, int]] = []
    names: list[str] = []
    if plan.ranges is not None:
        t0 = first_frame
        for start_s, end_s in plan.ranges:
            if not end_s > start_s:
                raise ImportSourceError(f"clip range {start_s}-{end_s} s ends before it starts")
            start, end = t0 + int(round(start_s * 1e9)), t0 + int(round(end_s * 1e9))
            start = max(start, int(times[0]))  # not before the first command
            if end > int(times[-1]) + period:
                raise ImportSourceError(f"clip range {start_s:g}:{end_s:g} s ends after the recording (it lasts "
                                        f"{(int(times[-1]) + period - t0) / 1e9:.2f} s)")
            if np.count_nonzero((times >= start) & (times < end)) == 0:
                raise ImportSourceError(f"clip range {start_s}-{end_s} s holds no commanded frame (the "
                                        f"recording lasts {(int(times[-1]) - t0) / 1e9:.2f} s)")
            clips.append((start, end))
    else:
        for segment, (i, j) in enumerate(_segments(times, plan.gap_s)):
            start, end = int(times[i]), int(times[j - 1]) + period
            if plan.seconds is None:
                clips.append((start, end))
                names.append(f"{plan.prefix}{segment:03d}")
                continue
            step = int(round(plan.seconds * 1e9))
            pieces = [(start + k * step, start + (k + 1) * step) for k in range((end - start) // step)]
            clips.extend(pieces)
            names.extend(f"{plan.prefix}{segment:03d}/{k:03d}" for k in range(len(pieces)))
    if not plan.segments or plan.ranges is not None:
        names = [f"{plan.prefix}{k:03d}" for k in range(len(clips))]
    planned = [(name, s, e) for name, (s, e) in zip(names, clips)]
    if plan.ranges is None and len(planned) > 1:  # a clip of one frame has no motion, no flow
        kept = [c for c in planned if np.count_nonzero((times >= c[1]) & (times < c[2])) >= 2]
        if not kept:
            raise ImportSourceError(f"every one of the {len(planned)} clips holds one frame: the gap "
                                    f"({plan.gap_s} s) is shorter than the time between frames "
                                    f"({period / 1e9:.3g} s)")
        if len(kept) < len(planned):
            warnings.warn(f"{len(planned) - len(kept)} clip(s) of one frame left out (pauses longer than the "
                          f"gap, {plan.gap_s} s, split the recording there)", stacklevel=2)
        planned = kept
    return planned


def check_coverage(source: str, frame_times: np.ndarray, command_times: np.ndarray) -> None:
    """Refuse commands that do not span the frames (within COVERAGE_TOLERANCE_S)."""
    if not len(command_times):
        raise ImportSourceError(f"{source}: no commands")
    tol = COVERAGE_TOLERANCE_S * 1e9
    first_frame, last_frame = int(frame_times[0]), int(frame_times[-1])
    first_cmd, last_cmd = int(command_times[0]), int(command_times[-1])
    if first_cmd > first_frame + tol or last_cmd < last_frame - tol:
        raise ImportSourceError(
            f"{source}: commands cover {first_cmd / 1e9:.2f}-{last_cmd / 1e9:.2f} s but the frames "
            f"span {first_frame / 1e9:.2f}-{last_frame / 1e9:.2f} s"
        )


def write_dataset(
    output: str | os.PathLike,
    *,
    camera: Camera,
    source: str,
    frames: Iterable[tuple[int, np.ndarray]],
    commands: Sequence[tuple[int, float, float]],
    plan: ClipPlan,
    image_format: str = "raw",
    progress: Progress | None = None,
    check_commands: str | None = None,
    mapping: dict | None = None,
) -> ImportSummary:
    """Write frames and commands in time order, then the planned clips.

    Parameters
    ----------
    frames : iterable of (t_ns, uint8[H, W])
        In time order, already at the camera's size.
    commands : sequence of (t_ns, forward_mps, yaw_radps)
        In any order.
    check_commands : str, optional
        When given (the source's name), refuse commands that do not cover the frames.
    mapping : dict, optional
        How the source's controls became velocity commands, stored in the dataset
        (``datasets info`` shows it).
    progress : callable, optional
        Called with the number of frames written so far.
    """
    commands = sorted(commands)
    command_times = np.asarray([c[0] for c in commands], np.int64)
    frame_times: list[int] = []
    next_cmd = 0
    if Path(output).is_dir():
        raise ImportSourceError(f"{output}: is a directory; give a file name ending in .mcap")
    try:
        writer = DatasetWriter(output, camera=camera, source=source, image_format=image_format, mapping=mapping)
    except OSError as error:
        raise ImportSourceError(f"{output}: cannot be written ({error.strerror})") from None
    try:
        for t_ns, image in frames:
            # Interleave: every command up to this frame goes in before it.
            while next_cmd < len(commands) and commands[next_cmd][0] <= t_ns:
                writer.add_command(*commands[next_cmd])
                next_cmd += 1
            writer.add_frame(t_ns, image)
            frame_times.append(t_ns)
            if progress is not None:
                progress(len(frame_times))
        if not frame_times:
            raise ImportSourceError(f"{source}: no frames")
        times = np.asarray(frame_times, np.int64)
        if check_commands is not None:
            check_coverage(check_commands, times, command_times)
        for command in commands[next_cmd:]:
            writer.add_command(*command)
        first_cmd = int(command_times[0]) if len(commands) else None
        clips = plan_clips(times, plan, commanded_from=first_cmd)
        if not clips:
            raise ImportSourceError(f"{source}: the recording is shorter than one clip")
        for name, start, end in clips:
            writer.add_clip(name, start, end)
    except BaseException:
        writer.abort()
        raise
    try:
        writer.close()
    except OSError as error:
        writer.abort()
        raise ImportSourceError(f"{output}: cannot be written ({error.strerror})") from None
    return ImportSummary(Path(output), len(frame_times), len(commands), len(clips),
                         (frame_times[-1] - frame_times[0]) / 1e9, camera)
