"""``imitgp inspect``: a program on a dataset's clips, as scores or in the Rerun viewer."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Annotated

import typer

from imitgp.cli._console import info
from imitgp.cli._options import ClipSeconds, Rotation, RotationSource
from imitgp.errors import DatasetError, ImitgpError


def _plain(value: float) -> float | None:
    return None if value is None or not math.isfinite(value) else float(value)


def _cell(value: float) -> str:
    return "-" if value is None or not math.isfinite(value) else f"{value:.4g}"


def _close_viewer(recording, serve: bool) -> None:
    """Flush the recording; when serving, keep the viewer up until Ctrl-C; disconnect."""
    recording.flush()
    if serve:
        import time

        try:
            while True:
                time.sleep(3600)
        except KeyboardInterrupt:
            pass
    recording.disconnect()


def _open_viewer(program, *, save: Path | None, spawn: bool, serve: bool, web_port: int, grpc_port: int,
                 **options):
    """``open_recording``, where ``--rerun`` serves the web viewer when no viewer window opens.

    Prints the address when serving; returns the recording and whether it is served.
    """
    from imitgp.view._display import busy_port, start_viewer, without_viewer
    from imitgp.view.rerun_program import open_recording

    fallback = start_viewer() if spawn else None  # None: a viewer listens, rec.spawn connects to it
    if fallback is not None:
        spawn, serve = False, True

    def cannot_serve(why: str) -> ImitgpError:
        if fallback is not None:
            return ImitgpError(without_viewer(f"{fallback}, and the web viewer cannot be served ({why})"))
        return ImitgpError(f"cannot serve the web viewer ({why}): choose other ports with --web-port and "
                           "--grpc-port, or write a recording with --save FILE")

    busy = busy_port(grpc_port, web_port) if serve else None
    if busy is not None:
        raise cannot_serve(f"port {busy} is in use")
    try:
        recording, url = open_recording(program, save=save, spawn=spawn, serve=serve, web_port=web_port,
                                        grpc_port=grpc_port, **options)
    except RuntimeError as error:  # Rerun's "Failed to listen: Address already in use"
        if not serve:
            raise
        raise cannot_serve(str(error)) from None
    if url:
        info(without_viewer(fallback, url=url, ports=(web_port, grpc_port)) if fallback is not None
             else f"serving the viewer at {url} (Ctrl-C to stop)")
    return recording, serve


def _inspect_run(run_dir: Path, *, spawn: bool, save: Path | None, serve: bool, as_json: bool,
                 final: Path | None = None) -> None:
    """A run directory: the Rerun run view, or (no viewer) its best program and front."""
    import json

    from imitgp.evolve.rundir import load_front
    from imitgp.program.tree import Program

    if serve:
        raise ImitgpError("inspect: --serve is for programs; for a run use --rerun or --save FILE")
    if spawn or save is not None:
        from imitgp.view._display import start_viewer, without_viewer
        from imitgp.view.rerun_run import inspect_run

        fallback = start_viewer() if spawn else None  # no viewer window: write RUN_DIR/run.rrd
        saved = inspect_run(run_dir, save=save, spawn=spawn and fallback is None)
        if fallback is not None:
            info(without_viewer(fallback, rrd=saved))
        elif save is not None:
            info(f"wrote {final or save}")
        return
    front = load_front(run_dir)
    best_path = run_dir / "best.json"
    best = Program.load(best_path) if best_path.is_file() else None
    if as_json:
        print(json.dumps({"run": str(run_dir), "front": [p.objectives for p in front],
                          "best": best.to_json() if best else None}, indent=2))
        return
    print(f"run {run_dir}: front of {len(front)} programs")
    for p in front:
        values = "  ".join(f"{k} {v:9.2f}" for k, v in p.objectives.items() if isinstance(v, (int, float))
                           and k != "size")
        print(f"  {values}  size {p.objectives.get('size', p.size):3d}  {p.hash}")
    if best is not None:
        values = ", ".join(f"{k} {v:.2f}" for k, v in best.objectives.items() if isinstance(v, (int, float))
                           and k != "size")
        print(f"best.json ({values}):")
        print(best.pretty())


def _inspect_course(path: Path, program, world: str, course: str | None, t_max: float | None, *, spawn: bool,
                    save: Path | None, serve: bool, web_port: int, grpc_port: int, jpeg_quality: int,
                    as_json: bool, final: Path | None = None) -> None:
    """A closed-loop course: the scores, or every node frame by frame with the path on the map."""
    from imitgp.data.camera import Camera
    from imitgp.evaluate.streaming import Controller
    from imitgp.sim.env import SimWorld
    from imitgp.sim.goal import drive

    camera_info = program.camera or {}
    size = (int(camera_info.get("width", 320)), int(camera_info.get("height", 160)))
    sim = SimWorld(world, size=size, hfov_deg=float(camera_info.get("hfov_deg", 100.0)))
    name = course or sim.courses[0]
    sim.world.course(name)  # WorldError naming the known ones
    limit = t_max if t_max is not None else sim.world.course(name).t_max
    viewing = spawn or serve or save is not None
    controller = Controller(program, sim.camera, keep=viewing, rotation="none")
    outputs: list[dict] = []
    run = drive(program, sim, name, t_max=limit, keep_frames=viewing, controller=controller,
                on_step=(lambda c: outputs.append(dict(c.outputs))) if viewing else None)
    if not viewing:
        if as_json:
            print(json.dumps({"program": str(path), "world": sim.world.name, **run.to_json()}, indent=2))
        else:
            print(program.pretty())
            verdict = f"reached in {run.time:.1f} s" if run.reached else f"not reached in {run.time:.0f} s"
            print(f"\n{sim.world.name} course {name}: {verdict}; G {run.G:.2f} s, C {run.C:.2f} s, closest "
                  f"{run.d_min:.2f} m from the goal, {run.faults} faulty frames")
        return
    from imitgp.view.rerun_program import course_blueprint, log_course

    recording, serve = _open_viewer(program, save=save, spawn=spawn, serve=serve, web_port=web_port,
                                    grpc_port=grpc_port, blueprint=course_blueprint(program),
                                    recording_id=f"{program.hash}-{sim.world.name}-{name}")
    log_course(program, run, outputs, sim.world, Camera.from_dict(sim.camera.to_dict()), recording=recording,
               jpeg_quality=jpeg_quality or None)
    _close_viewer(recording, serve)
    if save is not None:
        info(f"wrote {final or save} ({save.stat().st_size / 1e6:.1f} MB, {len(run.frames)} frames of {sim.world.name} "
             f"course {name}: {'reached' if run.reached else 'not reached'}, G {run.G:.1f}, C {run.C:.1f})")


def inspect(
    program: Annotated[Path, typer.Argument(
        help="A program JSON (e.g. runs/x/best.json), or a run directory (runs/x) for its Pareto "
             "fronts per generation, objectives over generations and best programs.",
        show_default=False)],
    dataset: Annotated[Path | None, typer.Option(
        help="The dataset to run it on. Default: the one the program records (provenance.dataset).",
        show_default=False)] = None,
    clip: Annotated[str | None, typer.Option(
        help="The clip to inspect (default: the first).", show_default=False)] = None,
    all_clips: Annotated[bool, typer.Option(
        "--all", help="Every clip (one after the other in the viewer).")] = False,
    clip_seconds: ClipSeconds = None,
    rotation: Rotation = RotationSource.auto,
    resize: Annotated[bool, typer.Option(
        "--resize/--native-size",
        help="Resize frames to the camera the program was evolved for (when it records one).")] = True,
    as_json: Annotated[bool, typer.Option("--json", help="Print the scores as JSON for scripts.")] = False,
    spawn: Annotated[bool, typer.Option(
        "--rerun", rich_help_panel="Viewer", help="Show it in a Rerun viewer (spawned).")] = False,
    save: Annotated[Path | None, typer.Option(
        rich_help_panel="Viewer", help="Write a Rerun recording (.rrd) instead of showing it.",
        show_default=False)] = None,
    force: Annotated[bool, typer.Option("--force", "-f", rich_help_panel="Viewer",
                                        help="Replace an existing --save file.")] = False,
    serve: Annotated[bool, typer.Option(
        "--serve", rich_help_panel="Viewer",
        help="Serve the Rerun web viewer; prints its address and waits for Ctrl-C.")] = False,
    web_port: Annotated[int, typer.Option(
        rich_help_panel="Viewer", help="Port of the web viewer (--serve).")] = 9090,
    grpc_port: Annotated[int, typer.Option(
        rich_help_panel="Viewer", help="Port of the data server (--serve).")] = 9876,
    jpeg_quality: Annotated[int, typer.Option(
        min=0, max=100, rich_help_panel="Viewer",
        help="JPEG quality of the logged images, used where it makes them smaller; 0: raw.")] = 85,
    world: Annotated[str | None, typer.Option(
        rich_help_panel="Closed loop",
        help="Drive the program in this simulated world instead of replaying a dataset (a built-in "
             "name or a world file); with --course.", show_default=False)] = None,
    course: Annotated[str | None, typer.Option(
        rich_help_panel="Closed loop", help="The course to drive (default: the world's first).",
        show_default=False)] = None,
    t_max: Annotated[float | None, typer.Option(
        rich_help_panel="Closed loop", help="Time limit, s (default: the course's own).",
        show_default=False)] = None,
) -> None:
    """Run a program on a dataset's clips: print its tree and scores, or show every node in Rerun.

    Scores: F and Y of formula (3) (cm/s, deg/s), the per-frame RMSEs, per clip and mean.

    Viewer (--rerun, --save, --serve): per frame the input, every node's output, the windows,
    the recorded (yellow) and evolved (red) commands as arrows and plots (docs/viewer.md).

    Examples:

      imitgp inspect runs/x/best.json --dataset demo.mcap

      imitgp inspect best.json --dataset demo.mcap --all --save best.rrd

      imitgp inspect best.json --world bookshelves --course a --save run.rrd   (closed loop)
    """
    from imitgp.cli._console import finite_range

    if sum((spawn, save is not None, serve)) > 1:
        raise ImitgpError("inspect: give one of --rerun, --save FILE, --serve")
    finite_range(clip_seconds, "--clip-seconds", low=0.0, high=86400.0)
    finite_range(t_max, "--t-max", low=0.0, high=3600.0)
    rotation = RotationSource(rotation).value
    final = save
    if save is not None:  # written under a temporary name, renamed when complete
        from imitgp._files import check_output, partial_path

        check_output(save, force=force, what="--save", inputs=((program, "the program being inspected"),
                                                               (dataset, "the dataset being read")))
        save = partial_path(save, keep_suffix=True)
    try:
        _inspect(program, dataset, clip, all_clips, clip_seconds, rotation, resize, as_json, spawn, save, serve,
                 web_port, grpc_port, jpeg_quality, world, course, t_max, final)
    except BaseException:
        if save is not None:
            save.unlink(missing_ok=True)
        raise
    if save is not None and save.is_file():
        save.replace(final)  # type: ignore[arg-type]


def _inspect(program: Path, dataset, clip, all_clips, clip_seconds, rotation, resize, as_json, spawn, save, serve,
             web_port, grpc_port, jpeg_quality, world, course, t_max, final) -> None:
    from imitgp.evaluate import clip_context, run_batched
    from imitgp.evaluate.context import rotation_source
    from imitgp.evaluate.objectives import imitation_score, mean_scores
    from imitgp.evaluate.scoring import program_data
    from imitgp.program.tree import Program

    if program.is_dir():
        _inspect_run(program, spawn=spawn, save=save, serve=serve, as_json=as_json, final=final)
        return
    if all_clips and clip is not None:
        raise ImitgpError("inspect: give --clip NAME or --all, not both")
    loaded = Program.load(program)
    if world is not None:
        _inspect_course(program, loaded, world, course, t_max, spawn=spawn, save=save, serve=serve,
                        web_port=web_port, grpc_port=grpc_port, jpeg_quality=jpeg_quality, as_json=as_json,
                        final=final)
        return
    if course is not None or t_max is not None:
        raise ImitgpError("inspect: --course and --t-max go with --world WORLD")
    viewing = spawn or serve or save is not None
    data = program_data(program, loaded, dataset=dataset, clips=[clip] if clip else [],
                        clip_seconds=clip_seconds, resize=resize, rotation=rotation)
    chosen = data.clips if all_clips else data.clips[:1]
    if not chosen:
        raise DatasetError(f"{data.path}: holds no clip")
    source = data.path
    used = sorted({rotation_source(c, rotation) for c in chosen})

    recording = None
    if viewing:
        from imitgp.view.rerun_program import log_program, log_summary

        recording, serve = _open_viewer(loaded, save=save, spawn=spawn, serve=serve, web_port=web_port,
                                        grpc_port=grpc_port)
    scores, errors = [], {}
    first_frame, start_ns = 0, None
    for data_clip in chosen:
        name = data_clip.name
        result = run_batched(loaded, clip_context(data_clip, rotation), keep=viewing)
        if not result.valid:
            errors[name] = result.error or "invalid"
        if viewing:
            start_ns = data_clip.stamps_ns[0] if start_ns is None else start_ns
            score = log_program(loaded, data_clip, result, recording=recording,
                                jpeg_quality=jpeg_quality or None, first_frame=first_frame,
                                time_offset_s=(data_clip.stamps_ns[0] - start_ns) / 1e9)
            first_frame += len(data_clip)
            info(f"{name}: {len(data_clip)} frames logged")
        else:
            score = imitation_score(name, data_clip.forward_cmps, data_clip.yaw_degps, result.forward, result.yaw)
        scores.append(score)
    mean = mean_scores(scores)

    if viewing:
        log_summary(loaded, scores, errors=errors, title=f"{program.name} on {source.name}", recording=recording)
        _close_viewer(recording, serve)
        if save is not None:
            info(f"wrote {final or save} ({save.stat().st_size / 1e6:.1f} MB, {first_frame} frames, "
                 f"{len(scores)} clip{'s' if len(scores) != 1 else ''})")
        return

    if as_json:
        print(json.dumps({
            "program": str(program), "hash": loaded.hash, "dataset": str(source), "rotation": "/".join(used),
            "clips": [{key: (_plain(v) if isinstance(v, float) else v) for key, v in s.to_json().items()}
                      | {"error": errors.get(s.clip)} for s in scores],
            "mean": {key: _plain(v) for key, v in mean.items()},
        }, indent=2))
        return
    print(loaded.pretty())
    print(f"size {loaded.size} nodes, depth {loaded.depth}, hash {loaded.hash}")
    print(f"\ndataset {source}; rotation for flow de-rotation: {'/'.join(used)}")
    print("F, Y: formula (3); RMSE: per frame; forward in cm/s, yaw in deg/s")
    header = f"{'clip':<16} {'frames':>7} {'F':>10} {'Y':>10} {'RMSE fwd':>10} {'RMSE yaw':>10}"
    print(header + "\n" + "-" * len(header))
    for s in scores:
        print(f"{s.clip:<16} {s.frames:>7} {_cell(s.F):>10} {_cell(s.Y):>10} {_cell(s.rmse_forward):>10} "
              f"{_cell(s.rmse_yaw):>10}" + (f"  invalid: {errors[s.clip]}" if s.clip in errors else ""))
    if len(scores) > 1:
        print(f"{'mean':<16} {sum(s.frames for s in scores):>7} {_cell(mean['F']):>10} {_cell(mean['Y']):>10} "
              f"{_cell(mean['rmse_forward']):>10} {_cell(mean['rmse_yaw']):>10}")
