"""``imitgp record``: make a dataset from a video + command log, a ROS bag, a
Donkeycar tub, or expert drives in the built-in simulator."""

from __future__ import annotations

import dataclasses
import math
from enum import Enum
from pathlib import Path
from typing import Annotated

import typer

from imitgp.cli._console import info, progress_bar
from imitgp.errors import ImportSourceError

SOURCES = "Source (give exactly one)"
CLIPS = "Clips"
CAMERA = "Camera and images"
BAG = "ROS bags"
TUB = "Donkeycar tubs"
SIM = "Simulator"


class ImageFormat(str, Enum):
    raw = "raw"
    png = "png"


def _ranges(text: str | None) -> list[tuple[float, float]] | None:
    """``'0:2.5,3:5.5'`` -> [(0, 2.5), (3, 5.5)]."""
    if text is None:
        return None
    ranges = []
    for part in text.split(","):
        try:
            start, end = (float(v) for v in part.split(":"))
        except ValueError:
            raise ImportSourceError(
                f"--clip-ranges: {part!r} is not START:END in seconds, e.g. 0:2.5,3:5.5") from None
        if not (math.isfinite(start) and math.isfinite(end) and 0 <= start < end):
            raise ImportSourceError(f"--clip-ranges: {part!r} must be START:END seconds with 0 <= START < END")
        ranges.append((start, end))
    return ranges


def record(
    output: Annotated[Path, typer.Option("--output", "-o", help="The dataset file to write (.mcap).",
                                         show_default=False)],
    from_video: Annotated[Path | None, typer.Option(
        help="A video (mp4, avi, mkv...) recorded by the robot's camera; needs --commands.",
        rich_help_panel=SOURCES, show_default=False)] = None,
    commands: Annotated[Path | None, typer.Option(
        help="CSV command log for --from-video, header time_s,forward_mps,yaw_radps "
             "(seconds from the first frame, m/s, rad/s left positive).",
        rich_help_panel=SOURCES, show_default=False)] = None,
    from_bag: Annotated[Path | None, typer.Option(
        help="A ROS 1 .bag file or a ROS 2 bag folder (sqlite3 or mcap storage).",
        rich_help_panel=SOURCES, show_default=False)] = None,
    from_tub: Annotated[Path | None, typer.Option(
        help="A Donkeycar tub v2 folder (manifest.json, catalogs, images/).",
        rich_help_panel=SOURCES, show_default=False)] = None,
    sim: Annotated[str | None, typer.Option(
        help="A built-in world name (e.g. corridor, bookshelves) or a world file; needs --expert.",
        rich_help_panel=SOURCES, show_default=False)] = None,
    expert: Annotated[bool, typer.Option(
        "--expert",
        help="With --sim: drive the courses with the geometry-aware expert.", rich_help_panel=SIM)] = False,
    size: Annotated[str | None, typer.Option(
        help="Frame size WIDTHxHEIGHT in the dataset. Default: 320x160 for videos, bags and the "
             "simulator; a tub keeps its own size.", rich_help_panel=CAMERA, show_default=False)] = None,
    hfov: Annotated[float | None, typer.Option(
        help="Horizontal field of view of the camera in degrees. Default: from CameraInfo in a bag, "
             "else 60 (video, bag), 120 (tub: Donkeycar's wide lens), 100 (simulator).",
        rich_help_panel=CAMERA, show_default=False)] = None,
    fps: Annotated[float | None, typer.Option(
        help="Frame rate of --from-video when its container states none or a wrong one.",
        rich_help_panel=CAMERA, show_default=False)] = None,
    image_format: Annotated[ImageFormat, typer.Option(
        help="raw: mono8 Image messages in zstd chunks (fast reads); png: CompressedImage "
             "(a little smaller, ~8x slower to read).", rich_help_panel=CAMERA)] = ImageFormat.raw,
    clip_seconds: Annotated[float | None, typer.Option(
        help="Cut the recording (each segment of it) into clips of this many seconds.",
        rich_help_panel=CLIPS, show_default=False)] = None,
    clip_ranges: Annotated[str | None, typer.Option(
        help="Explicit clips START:END,START:END in seconds from the first frame.",
        rich_help_panel=CLIPS, show_default=False)] = None,
    gap: Annotated[float | None, typer.Option(
        help="A pause between frames longer than this (s) starts a new clip. Default: 0.5 for "
             "tubs, 1.0 for bags, none for videos.", rich_help_panel=CLIPS, show_default=False)] = None,
    image_topic: Annotated[str | None, typer.Option(
        help="Image topic of the bag (Image or CompressedImage); found when there is one.",
        rich_help_panel=BAG, show_default=False)] = None,
    cmd_topic: Annotated[str | None, typer.Option(
        help="Command topic of the bag (Twist or TwistStamped); found when there is one.",
        rich_help_panel=BAG, show_default=False)] = None,
    no_commands: Annotated[bool, typer.Option(
        "--no-commands", help="Import a bag that has images but no command topic (no /cmd_vel "
        "is written; readers see zero commands): for viewing or driving, not for imitation.", rich_help_panel=BAG)] = False,
    max_yaw_deg: Annotated[float, typer.Option(
        help="Tub: yaw rate (deg/s) of a full steering angle (user/angle = +-1).",
        rich_help_panel=TUB)] = 90.0,
    max_forward: Annotated[float, typer.Option(
        help="Tub: forward speed (m/s) of full throttle (user/throttle = 1).", rich_help_panel=TUB)] = 1.0,
    invert_angle: Annotated[bool, typer.Option(
        "--invert-angle",
        help="Tub: flip the steering sign (for cars whose +angle steers left).",
        rich_help_panel=TUB)] = False,
    courses: Annotated[str | None, typer.Option(
        help="With --sim: comma-separated course names (default: every course of the world).",
        rich_help_panel=SIM, show_default=False)] = None,
    clips: Annotated[int | None, typer.Option(
        help="With --sim: number of clips to record (default: the world's own).",
        rich_help_panel=SIM, show_default=False)] = None,
    seconds: Annotated[float | None, typer.Option(
        help="With --sim: length of each clip in seconds.", rich_help_panel=SIM, show_default=False)] = None,
    seed: Annotated[int, typer.Option(help="With --sim: random seed (starts, command noise).", min=0,
                                      rich_help_panel=SIM)] = 0,
    force: Annotated[bool, typer.Option("--force", "-f", help="Overwrite OUTPUT if it exists.")] = False,
) -> None:
    """Record a dataset (MCAP, ROS 2 messages) from a video + command log, a bag, a tub or the simulator.

    Every source gives the same format: mono8 images, /cmd_vel Twist, CameraInfo,
    named clips; the simulator adds /odom and /goal.

    Examples:

      imitgp record --from-video run1.mp4 --commands run1.csv --clip-seconds 2.5 -o lab.mcap

      imitgp record --from-bag my_ros2_bag/ --image-topic /camera/image_raw -o lab.mcap

      imitgp record --from-tub data/tub_1/ --max-yaw-deg 60 -o track.mcap

      imitgp record --sim corridor --expert -o corridor-sim.mcap
    """
    from imitgp.data.importers._common import parse_size

    given = [name for name, value in (("--from-video", from_video), ("--from-bag", from_bag),
                                      ("--from-tub", from_tub), ("--sim", sim)) if value is not None]
    if len(given) != 1:
        raise ImportSourceError(
            "give exactly one source: --from-video (with --commands), --from-bag, --from-tub or --sim"
            + (f" (got {', '.join(given)})" if given else ""))
    from imitgp._files import check_output
    from imitgp.cli._console import checked, finite_range
    from imitgp.data.camera import MAX_SIDE, check_hfov

    check_output(output, force=force, what="-o", inputs=(
        (from_video, "the video being read"), (commands, "the command log being read")))
    if clip_seconds is not None and clip_ranges is not None:
        raise ImportSourceError("give --clip-seconds or --clip-ranges, not both")
    finite_range(clip_seconds, "--clip-seconds", low=0.0, high=86400.0)
    finite_range(gap, "--gap", low=0.0, high=86400.0)
    finite_range(fps, "--fps", low=0.0, high=1000.0)
    finite_range(seconds, "--seconds", low=0.0, high=3600.0)
    finite_range(clips, "--clips", low=1, high=10000, low_open=False)
    finite_range(max_yaw_deg, "--max-yaw-deg", low=0.0, high=3600.0)
    finite_range(max_forward, "--max-forward", low=0.0, high=100.0)
    if hfov is not None:
        checked(check_hfov, hfov, "--hfov")
    if output.suffix != ".mcap":
        info(f"note: {output} does not end in .mcap; other tools may not recognise it")
    frame_size = parse_size(size) if size else None
    if frame_size is not None and max(frame_size) > MAX_SIDE:
        raise ImportSourceError(f"--size {size}: at most {MAX_SIDE} pixels a side")
    ranges = _ranges(clip_ranges)

    if sim is not None:
        _record_sim(sim, output, expert=expert, courses=courses, clips=clips, seconds=seconds,
                    seed=seed, size=frame_size, hfov=hfov)
        return

    # only what the user gave: every default (size, field of view, how clips are cut) is the
    # importer's own, the same from the command line and from Python
    given = {key: value for key, value in (("size", frame_size), ("hfov_deg", hfov)) if value is not None}
    cut = {key: value for key, value in (("seconds", clip_seconds), ("ranges", ranges), ("gap_s", gap))
           if value is not None}
    with progress_bar(f"recording {output.name}") as update:
        if from_video is not None:
            from imitgp.data.importers import video

            if commands is None:
                raise ImportSourceError("--from-video needs --commands CSV (time_s,forward_mps,yaw_radps)")
            summary = video.import_video(
                from_video, commands, output, fps=fps, plan=dataclasses.replace(video.DEFAULT_PLAN, **cut),
                image_format=image_format.value, progress=update, **given)
        elif from_bag is not None:
            from imitgp.data.importers import bag

            summary = bag.import_bag(
                from_bag, output, image_topic=image_topic, cmd_topic=cmd_topic, allow_no_commands=no_commands,
                plan=dataclasses.replace(bag.DEFAULT_PLAN, **cut), image_format=image_format.value,
                progress=update, **given)
        else:
            from imitgp.data.importers import tub

            summary = tub.import_tub(
                from_tub, output, max_yaw_deg=max_yaw_deg, max_forward_mps=max_forward,
                invert_angle=invert_angle, plan=dataclasses.replace(tub.DEFAULT_PLAN, **cut),
                image_format=image_format.value, progress=update, **given)
    cam = summary.camera
    info(f"wrote {summary.output}: {summary.frames} frames {cam.width}x{cam.height}, "
         f"{summary.commands} commands, {summary.clips} clips, {summary.duration_s:.1f} s")


def _record_sim(world: str, output: Path, *, expert: bool, courses: str | None, clips: int | None,
                seconds: float | None, seed: int, size: tuple[int, int] | None, hfov: float | None) -> None:
    if not expert:
        raise ImportSourceError("--sim needs --expert (the only built-in driver so far)")
    from imitgp.sim.demos import record_demonstrations

    with progress_bar(f"driving {world}") as update:
        summary = record_demonstrations(
            world, output, courses=courses.split(",") if courses else None, clips=clips,
            seconds=seconds, seed=seed, progress=lambda done, total: update(done),
            **{key: value for key, value in (("size", size), ("hfov_deg", hfov)) if value is not None})
    info(f"wrote {output}: " + ", ".join(f"{k} {v}" for k, v in summary.items()))
