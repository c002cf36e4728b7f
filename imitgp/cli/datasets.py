"""``imitgp datasets``: look into dataset files and export them (clips, ROS 2 bags)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from imitgp.cli import _console

app = typer.Typer(help="Look into dataset files (MCAP) and export them.", no_args_is_help=True)


def _format_info(d: dict) -> str:
    lines = [f"{d['path']}"]
    version = d["format_version"]
    lines.append(f"  format      {'imitgp v' + str(version) if version else 'plain ROS 2 MCAP (no imitgp records)'}"
                 + (f"; source: {d['source']}" if d["source"] else ""))
    if d["recovered"]:
        lines.append("  state       DAMAGED: read from its complete chunks only")
    rate = f"{d['frame_rate_hz']:.2f} Hz" if d["frame_rate_hz"] else "n/a"
    lines.append(f"  frames      {d['frames']} on {d['image_topic']}, {rate}, {d['duration_s']:.2f} s")
    if d["camera"]:
        cam = d["camera"]
        lines.append(f"  resolution  {cam['width']}x{cam['height']}, field of view "
                     f"{cam['hfov_deg']:.1f} x {cam['vfov_deg']:.1f} deg")
    cmd = d["commands"]
    if cmd:
        lines.append(f"  commands    {cmd['count']} on {d['cmd_topic']}: forward "
                     f"{cmd['forward_mps'][0]:.3f}..{cmd['forward_mps'][1]:.3f} m/s "
                     f"({cmd['forward_cmps'][0]:.1f}..{cmd['forward_cmps'][1]:.1f} cm/s), yaw "
                     f"{cmd['yaw_radps'][0]:.3f}..{cmd['yaw_radps'][1]:.3f} rad/s "
                     f"({cmd['yaw_degps'][0]:.1f}..{cmd['yaw_degps'][1]:.1f} deg/s)")
    else:
        lines.append("  commands    none")
    mapping = d.get("mapping")
    if mapping:
        shown = ", ".join(f"{k} {v}" for k, v in mapping.items() if k not in ("yaw_radps", "forward_mps"))
        lines.append(f"  mapping     {shown}")
        for key in ("yaw_radps", "forward_mps"):
            if key in mapping:
                lines.append(f"              {key} = {mapping[key]}")
    lines.append("  topics")
    width = max(len(t["topic"]) for t in d["topics"])
    for t in d["topics"]:
        lines.append(f"    {t['topic']:<{width}}  {t['messages']:>7}  {t['type']}")
    clips = d["clips"]
    lines.append(f"  clips       {len(clips)}")
    width = max(len(c["name"]) for c in clips)
    for c in clips[:50]:
        lines.append(f"    {c['name']:<{width}}  start {c['start_s']:8.2f} s  "
                     f"length {c['duration_s']:6.2f} s  {c['frames']:5d} frames")
    if len(clips) > 50:
        lines.append(f"    ... {len(clips) - 50} more (see --json)")
    return "\n".join(lines)


@app.command()
def info(
    file: Annotated[Path, typer.Argument(help="The dataset (.mcap) to describe.", show_default=False)],
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON for scripts instead of a table.")] = False,
) -> None:
    """Describe a dataset: topics, clips, frames, duration, frame rate, resolution, commands.

    The frame rate is the median over consecutive frames; command ranges are given
    in the file's SI units and in the controllers' cm/s and deg/s.
    """
    from imitgp.data.info import describe
    from imitgp.data.reader import Dataset

    with Dataset.open(file) as ds:
        description = describe(ds)
    if as_json:
        print(json.dumps(description, indent=2))
    else:
        print(_format_info(description))


@app.command()
def export(
    file: Annotated[Path, typer.Argument(help="The dataset (.mcap).", show_default=False)],
    clip: Annotated[str | None, typer.Option("--clip", "-c", help="The clip to export with --video/--csv "
                                             "(see datasets info).", show_default=False)] = None,
    video: Annotated[Path | None, typer.Option(
        help="Write the clip's frames as a video: .avi (MJPG), .mp4 (mp4v) or .mkv (lossless FFV1).",
        show_default=False)] = None,
    csv: Annotated[Path | None, typer.Option(
        help="Write the clip's per-frame commands as CSV time_s,forward_mps,yaw_radps "
             "(the format record --from-video reads).", show_default=False)] = None,
    rosbag2: Annotated[Path | None, typer.Option(
        "--rosbag2", help="Write the whole dataset as a ROS 2 bag folder (metadata.yaml + MCAP storage; "
        "every message as it is, clips in custom_data) for ros2 bag info/play DIR.",
        show_default=False)] = None,
    force: Annotated[bool, typer.Option("--force", "-f", help="Replace an existing --video or --csv file, "
                                        "or a --rosbag2 folder that is not empty.")] = False,
) -> None:
    """Export one clip as a video and/or a command CSV, or the whole dataset as a ROS 2 bag.

    Examples:

      imitgp datasets export lab.mcap --clip clip-001 --video c.mkv --csv c.csv

      imitgp datasets export lab.mcap --rosbag2 bags/lab    # then: ros2 bag play bags/lab
    """
    from imitgp.errors import DatasetError

    if video is None and csv is None and rosbag2 is None:
        raise DatasetError("give --video FILE, --csv FILE and/or --rosbag2 DIR to say what to export")
    if (video is not None or csv is not None) and clip is None:
        raise DatasetError("--video and --csv export one clip: give --clip NAME (see imitgp datasets info)")
    if clip is not None and video is None and csv is None:
        raise DatasetError("--clip chooses the clip of --video/--csv; --rosbag2 exports every clip")
    from imitgp._files import check_output
    from imitgp.data.export import video_fourcc

    reading = ((file, "the dataset being read"),)
    if video is not None:
        check_output(video, force=force, inputs=reading, what="--video")
        video_fourcc(video)
    if csv is not None:
        check_output(csv, force=force, inputs=(*reading, (video, "the --video output")), what="--csv")
    from imitgp.data.reader import Dataset

    with Dataset.open(file) as ds:
        data = ds.clip(clip) if clip is not None else None  # a wrong clip name fails before any writing
        if rosbag2 is not None:
            from imitgp.data.export_rosbag2 import export_rosbag2

            bag = export_rosbag2(ds, rosbag2, force=force)
            _console.info(f"wrote {bag.path}: {bag.messages} messages on {len(bag.topics)} topics, "
                          f"{bag.clips} clips (ros2 bag info {bag.path})")
    if data is None:
        return
    from imitgp.data.export import write_clip_csv, write_clip_video

    if video is not None:
        write_clip_video(data, video)
        _console.info(f"wrote {video}: {len(data)} frames")
    if csv is not None:
        write_clip_csv(data, csv)
        _console.info(f"wrote {csv}: {len(data)} commands")
