"""``imitgp drive``: run a controller on a video as if live (the streaming interpreter)."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from imitgp.cli._console import info, progress_bar


def drive(
    program: Annotated[Path, typer.Argument(help="The controller (a program JSON, e.g. runs/x/best.json).",
                                            show_default=False)],
    video: Annotated[Path, typer.Option(help="The video to drive on (any format OpenCV reads).",
                                        show_default=False)],
    commands_out: Annotated[Path | None, typer.Option(
        help="Write the commands as CSV time_s,forward_mps,yaw_radps (SI; the format "
             "record --from-video reads). Default: print them to stdout.", show_default=False)] = None,
    hfov: Annotated[float | None, typer.Option(
        help="Horizontal field of view of the video's camera, degrees, when the program records no "
             "camera. Default: 60, as record --from-video.", show_default=False)] = None,
    fps: Annotated[float | None, typer.Option(
        help="Frame rate, when the video states none or a wrong one.", show_default=False)] = None,
    force: Annotated[bool, typer.Option("--force", "-f", help="Replace an existing --commands-out file.")] = False,
    rotation: Annotated[str, typer.Option(
        help="Rotation to de-rotate optical flow by: visual (estimated from consecutive frames, as "
             "fitness does without odometry) or none.")] = "visual",
) -> None:
    """Run a controller frame by frame on a video, as a robot would, and give its commands.

    Frames are turned to gray and resized to the camera the program was evolved for.
    The rotation used to de-rotate optical flow is estimated from the frames (a video
    has no odometry). Commands are clipped to the program's limits (the robot's, set by
    the recipe that evolved it). Steps that give a non-finite command return the safe
    command (0, 0), bounded, and are counted.
    """
    import numpy as np

    from imitgp.data.camera import Camera
    from imitgp.data.importers.video import open_video, video_frames
    from imitgp.data.units import cmps_to_mps, degps_to_radps
    from imitgp.evaluate.streaming import Controller
    from imitgp.program.tree import Program

    from imitgp._files import atomic_write_text, check_output
    from imitgp.cli._console import checked
    from imitgp.data.camera import check_hfov

    if commands_out is not None:
        check_output(commands_out, force=force, what="--commands-out",
                     inputs=((video, "the video being read"), (program, "the program being run")))
    if hfov is not None:
        checked(check_hfov, hfov, "--hfov")
    controller_program = Program.load(program)
    camera_info = controller_program.camera
    capture, rate, count = open_video(video, fps)
    if camera_info:
        camera = Camera.from_dict(camera_info)
    else:
        import cv2

        from imitgp.data.importers._common import DEFAULT_SIZE
        from imitgp.data.importers.video import DEFAULT_VIDEO_HFOV_DEG

        native = (int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)), int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT)))
        camera = Camera.from_hfov(*native, hfov if hfov is not None else DEFAULT_VIDEO_HFOV_DEG).resized(*DEFAULT_SIZE)
    if rotation not in ("visual", "none"):
        from imitgp.errors import ImitgpError

        raise ImitgpError(f"--rotation {rotation!r} must be visual or none (a video has no odometry)")
    controller = Controller(controller_program, camera, rotation=rotation)
    rows = []
    with progress_bar(f"driving {video.name}", total=count or None) as update:
        for index, (t_ns, frame) in enumerate(video_frames(capture, video, rate, (camera.width, camera.height))):
            forward, yaw = controller.step(frame, 1.0 / rate)
            rows.append((t_ns / 1e9, float(cmps_to_mps(forward)), float(degps_to_radps(yaw))))
            update(index + 1)
    lines = ["time_s,forward_mps,yaw_radps"] + [f"{t:.6f},{v:.9g},{w:.9g}" for t, v, w in rows]
    if commands_out is not None:
        atomic_write_text(commands_out, "\n".join(lines) + "\n")
    else:
        sys.stdout.write("\n".join(lines) + "\n")
    yaw_degps = np.degrees([w for _, _, w in rows])
    info(f"drove {len(rows)} frames at {rate:.3g} Hz: yaw {yaw_degps.min():.1f}..{yaw_degps.max():.1f} deg/s, "
         f"{controller.faults} faults" + (f" (last: {controller.last_error})" if controller.faults else "")
         + (f"; wrote {commands_out}" if commands_out else ""))
