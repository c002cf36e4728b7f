"""``imitgp evolve`` and ``imitgp eval``: run an experiment, score a program."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Annotated

import typer

from imitgp.cli._console import info, score_table
from imitgp.cli._options import ClipSeconds, Rotation, RotationSource


def _format_seconds(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    minutes, secs = divmod(int(seconds), 60)
    return f"{minutes}m{secs:02d}s" if minutes else f"{secs}s"


def evolve(
    recipe: Annotated[Path, typer.Argument(help="The experiment recipe (TOML), e.g. recipes/corridor.toml.",
                                           show_default=False)],
    out: Annotated[Path | None, typer.Option(
        help="Run directory. Default: the recipe's [output] dir, else runs/<name> (runs/<name>-2... "
             "when taken).", show_default=False)] = None,
    seed: Annotated[int | None, typer.Option(help="Override the recipe's random seed (0 or more).", min=0,
                                                show_default=False)] = None,
    workers: Annotated[int | None, typer.Option(
        help="Worker processes (0: all cores). Default: the recipe's.", min=0, max=1024,
        show_default=False)] = None,
    resume: Annotated[Path | None, typer.Option(
        help="Continue a stopped run from its checkpoint (same recipe and seed).", show_default=False)] = None,
    set_: Annotated[list[str] | None, typer.Option(
        "--set", help="Override a recipe value, TABLE.KEY=VALUE (a TOML value), e.g. --set learning.folds=0 "
                      "--set evolution.generations=10; repeatable (give the same ones to --resume).",
        show_default=False)] = None,
    ray_address: Annotated[str | None, typer.Option(
        "--ray-address", help="Evaluate on the Ray cluster at this address (ray start --head prints it); "
                              "sets [executor] kind = \"ray\".", show_default=False)] = None,
) -> None:
    """Evolve controllers with grammar-guided GP and NSGA-II islands, phase by phase.

    Each phase scores programs by imitation of a recorded dataset (F, Y: formula 3) or by
    goal reaching vs contact in a simulated world (G, C: formula 2). Writes the run
    directory: recipe.toml, run.json, history.parquet, checkpoint.json (every
    generation), front.json and best.json (the selected controller). Ctrl-C (or SIGTERM)
    stops after checkpointing; --resume continues to exactly the same end.
    """
    import signal

    from rich.console import Console
    from rich.live import Live
    from rich.table import Table

    from imitgp.cli._console import HEADERS
    from imitgp.evolve.run import GenerationReport
    from imitgp.evolve.run import evolve as run_evolve

    def _terminate(signum, frame):  # a scheduler's SIGTERM stops like Ctrl-C: checkpoint, then exit
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, _terminate)
    console = Console(stderr=True)
    live = Live(console=console, transient=False, auto_refresh=False) if console.is_terminal else None

    def show(report: GenerationReport) -> None:
        table = Table(title=f"generation {report.generation}/{report.generations}  phase {report.phase + 1}  "
                            f"{report.evaluations} evaluations, {report.evaluations_per_s:.1f}/s  "
                            f"time left {_format_seconds(report.seconds_left)}", title_justify="left")
        table.add_column("island")
        for name in report.names:
            table.add_column(f"best {HEADERS.get(name, name)}", justify="right")
        for i, values in enumerate(report.best):
            table.add_row(str(i), *(f"{v:.1f}" for v in values))
        extra = f"front {report.front_size}" + (f", best validation {report.validation:.1f}"
                                                if report.validation is not None else "")
        if report.baselines:
            b = report.baselines
            extra += (f"; to beat on {b['set']}: constant F/Y {b['constant']['F']:.1f}/{b['constant']['Y']:.1f},"
                      f" ridge {b['ridge']['F']:.1f}/{b['ridge']['Y']:.1f}")
        if report.cache and report.cache.get("hit_rate") is not None:
            extra += (f"; cache {100 * report.cache['hit_rate']:.0f}% hits, "
                      f"{report.cache['bytes'] / 2**20:.0f} MB")
        if report.faults:
            extra += f"; {report.faults} faults (run.json)"
        if live is not None:
            from rich.console import Group
            from rich.text import Text

            live.update(Group(table, Text(extra + ("  (migrated)" if report.migrated else ""))), refresh=True)
        else:
            bests = " ".join("/".join(f"{v:.1f}" for v in values) for values in report.best)
            info(f"gen {report.generation}/{report.generations} {'/'.join(report.names)} per island {bests}; "
                 f"{extra}; {report.evaluations_per_s:.1f} evals/s; left {_format_seconds(report.seconds_left)}")

    from imitgp.evolve.recipe import parse_override

    overrides: dict = {}
    for text in set_ or []:
        section, key, value = parse_override(text)
        overrides.setdefault("" if section == "recipe" else section, {})[key] = value
    if ray_address is not None:
        overrides.setdefault("executor", {}).update(kind="ray", address=ray_address)
    if live is not None:
        live.start()
    try:
        run_dir = run_evolve(recipe, out=out, seed=seed, workers=workers, resume=resume, progress=show,
                             overrides=overrides)
    finally:
        if live is not None:
            live.stop()
    best = json.loads((run_dir / "best.json").read_text())
    run_info = json.loads((run_dir / "run.json").read_text())
    info(summary(best, run_info, run_dir))


def summary(best: dict, run_info: dict, run_dir: Path) -> str:
    """The end of a run: best.json on every set of the last phase, beside the baselines
    fitted on the training clips (imitation)."""
    objectives = best["objectives"]
    phase = (run_info.get("phases") or [{"evaluation": "imitation", "objectives": ["F", "Y"],
                                         "details": ["rmse_forward", "rmse_yaw"]}])[-1]
    columns = (*phase["objectives"], *phase.get("details", []))
    imitation = phase["evaluation"] == "imitation"
    baselines = (phase.get("baselines") or {}) if imitation else {}
    learning = run_info.get("learning") or {}
    folds = learning.get("folds", 0) if imitation and (learning.get("coefficients") or learning.get("scaling")) else 0
    rows = [("train", "evolved" + ("*" if folds >= 2 else ""), objectives)]
    rows += [("train", name, scores) for name, scores in (baselines.get("train") or {}).items()]
    chosen_on_validation = (best.get("provenance") or {}).get("selected_on") == "validation"
    for which in ("validation", "test"):
        if objectives.get(which):
            mark = "+" if which == "validation" and chosen_on_validation else ""
            rows.append((which, "evolved" + mark, objectives[which]))
            rows += [(which, name, scores) for name, scores in (baselines.get(which) or {}).items()]
    where = f"rotation {phase.get('rotation', '?')}" if imitation else f"world {phase.get('train', {}).get('world')}"
    lines = [f"done: {run_dir}/best.json ({objectives['size']} nodes; {where})", score_table(rows, columns)]
    if folds >= 2:
        lines.append(f"* out of fold: each training clip predicted by the fit on the others ({folds} folds)")
    if chosen_on_validation and objectives.get("validation"):
        lines.append("+ best.json was chosen on these clips (select_on), among the last front and the best here of "
                     "the earlier ones; a test set is the unbiased estimate")
    driven = objectives.get("test_world")
    if driven:
        courses = driven.get("courses") or []
        lines.append(f"closed loop in {driven['world']}: goal reached on {sum(c['reached'] for c in courses)} of "
                     f"{len(courses)} courses, G {driven['G']:.1f} s, C {driven['C']:.1f} s (formula 2)")
    if imitation:
        lines.append("F, Y: formula (3) per clip, mean over clips; RMSE: per frame, pooled. constant: training "
                     "means; ridge: ridge regression on downsampled pixels (docs/learning.md)")
    else:
        lines.append("G, C: formula (2), mean over courses (G: time to the goal, or t_max + d_min / 0.1 m/s; "
                     "C: seconds within 18 cm of an obstacle); reached: courses whose goal was reached")
    return "\n".join(lines)


def evaluate(
    program: Annotated[Path, typer.Argument(help="A program JSON (e.g. runs/x/best.json).", show_default=False)],
    dataset: Annotated[Path | None, typer.Option(
        help="The dataset to score on. Default: the one in the program's provenance.",
        show_default=False)] = None,
    clips: Annotated[str | None, typer.Option(
        help="Comma-separated clips: names, globs (seg-2/*) or time ranges START:END in seconds. "
             "Default: the run's train, validation and test sets (each scored apart), else every clip.",
        show_default=False)] = None,
    clip_seconds: ClipSeconds = None,
    rotation: Rotation = RotationSource.auto,
    live: Annotated[bool, typer.Option(
        "--live", help="Score the streaming controller stepping through the frames (as a robot runs it) "
                       "instead of the batched interpreter; the two agree.")] = False,
    baselines: Annotated[bool, typer.Option(
        "--baselines/--no-baselines", help="Score the constant predictor and ridge BC, fitted on the run's "
                                           "training clips, beside the program.")] = True,
    world: Annotated[str | None, typer.Option(
        rich_help_panel="Goal reaching (closed loop)",
        help="Drive the program in this simulated world instead (a built-in name or a world file): "
             "G, C (formula 2), goal reached and time per course.", show_default=False)] = None,
    courses: Annotated[str | None, typer.Option(
        rich_help_panel="Goal reaching (closed loop)",
        help="With --world: learning (the world's courses, default), test (those of its -test sibling, "
             "obstacles moved), or comma-separated course names.", show_default=False)] = None,
    t_max: Annotated[float | None, typer.Option(
        rich_help_panel="Goal reaching (closed loop)",
        help="With --world: time limit per course, s. Default: each course's own (the world file's).",
        show_default=False)] = None,
    plot: Annotated[Path | None, typer.Option(
        rich_help_panel="Goal reaching (closed loop)",
        help="With --world: draw the trajectories on the world's map (PNG), as Figs. 9-12 of the paper.",
        show_default=False)] = None,
    force: Annotated[bool, typer.Option("--force", "-f", rich_help_panel="Goal reaching (closed loop)",
                                        help="Replace an existing --plot file.")] = False,
    per_clip: Annotated[bool, typer.Option("--per-clip", help="Also list every clip's scores.")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON for scripts.")] = False,
) -> None:
    """Score a program: by imitation of recorded driving (F, Y; formula 3) beside the baselines,
    or with --world by driving it in a simulated world (G, C; formula 2).

    Imitation: frames are resized to the camera the program was evolved for (filter sizes
    are in pixels of that camera); the program runs as stored (its fitted coefficients,
    scaling and command limits); the constant predictor and ridge behaviour cloning are
    fitted on the run's training clips and scored on the same clips, in the same units.

    Goal reaching: the streaming controller drives with its own commands, seeing the 10 Hz
    camera (at the program's camera size), the rotation since the last frame and the target.
    """
    from imitgp.cli._console import finite_range
    from imitgp.program.tree import Program

    finite_range(t_max, "--t-max", low=0.0, high=3600.0)
    finite_range(clip_seconds, "--clip-seconds", low=0.0, high=86400.0)
    if plot is not None:
        from imitgp._files import check_output
        from imitgp.sim.render import check_image_path

        check_output(plot, force=force, what="--plot", inputs=((program, "the program being scored"),))
        check_image_path(plot)
    loaded = Program.load(program)
    if world is not None:
        _evaluate_in_world(program, loaded, world, courses, t_max, plot, as_json)
        return
    if plot is not None or courses is not None or t_max is not None:
        from imitgp.errors import ImitgpError

        raise ImitgpError("--courses, --t-max and --plot go with --world WORLD")
    _evaluate_on_clips(program, loaded, dataset, clips, clip_seconds, RotationSource(rotation).value, live,
                       baselines, per_clip, as_json)


def _evaluate_on_clips(program, loaded, dataset, clips, clip_seconds, rotation, live, baselines, per_clip,
                       as_json) -> None:
    from imitgp.evaluate.context import rotation_source
    from imitgp.evaluate.scoring import baselines_for, finite, program_data, score, score_live

    patterns = [c.strip() for c in clips.split(",") if c.strip()] if clips else []
    data = program_data(program, loaded, dataset=dataset, clips=patterns, clip_seconds=clip_seconds,
                        rotation=rotation)
    results, faults = {}, 0
    for group in data.groups:
        if live:
            results[group.name], mine = score_live(loaded, group.clips, rotation=rotation)
            faults += mine
        else:
            results[group.name] = score(loaded, group.clips, rotation=rotation)
    used = sorted({rotation_source(c, rotation) for c in data.clips})
    fitted, why_not = baselines_for(program, loaded, data.groups) if baselines else ({}, "--no-baselines")
    if as_json:
        out = {"program": str(program), "dataset": str(data.path), "rotation": "/".join(used),
               "interpreter": "streaming" if live else "batched", "faults": faults,
               "sets": {name: {**{k: finite(v) for k, v in {**r.objectives, **r.details}.items()},
                               "clips": r.parts, "error": r.error,
                               "baselines": {b: {k: finite(v) for k, v in s.items()}
                                             for b, s in fitted.get(name, {}).items()}}
                        for name, r in results.items()},
               "baselines_note": why_not}
        print(json.dumps(out, indent=2))
        return
    print(f"{program} on {data.path} ({'streaming controller' if live else 'batched'}; rotation "
          f"{'/'.join(used)}{f'; {faults} faulty steps' if faults else ''})")
    if per_clip:
        width = max(len(c.name) for c in data.clips)
        print(f"{'clip':<{width}}  {'frames':>6}  {'F':>9}  {'Y':>9}  {'RMSE fwd':>9}  {'RMSE yaw':>9}")
        for result in results.values():
            for s in result.parts:
                print(f"{s['clip']:<{width}}  {s['frames']:>6}  {s['F']:9.2f}  {s['Y']:9.2f}  "
                      f"{s['rmse_forward']:9.2f}  {s['rmse_yaw']:9.2f}")
    rows = []
    for name, result in results.items():
        rows.append((name, "evolved", {**result.objectives, **result.details}))
        rows += [(name, b, s) for b, s in fitted.get(name, {}).items()]
    print(score_table(rows))
    print("F, Y: formula (3) per clip, mean over clips (cm/s, deg/s); RMSE: per frame, pooled"
          + (f"; baselines left out: {why_not}" if why_not else "; baselines fitted on the run's training clips"))
    invalid = [(name, r.error) for name, r in results.items() if not r.valid]
    if invalid:
        from imitgp.errors import EvaluationError

        raise EvaluationError(f"the program is invalid on the {invalid[0][0]} clips: {invalid[0][1]}")


def _evaluate_in_world(program, loaded, world, courses, t_max, plot, as_json) -> None:
    from imitgp.sim.goal import GoalSpec, course_names

    world_name, names = course_names(world, courses)
    camera = loaded.camera or {}
    size = (int(camera.get("width", 320)), int(camera.get("height", 160)))
    spec = GoalSpec(world=world_name, courses=names, t_max=t_max, size=size,
                    hfov_deg=float(camera.get("hfov_deg", 100.0)))
    evaluator = spec.build()
    runs = evaluator.runs(loaded)
    rows = [(r.course, "", {"G": r.G, "C": r.C, "reached": float(r.reached), "time": r.time, "d_min": r.d_min})
            for r in runs]
    mean = {"G": sum(r.G for r in runs) / len(runs), "C": sum(r.C for r in runs) / len(runs),
            "reached": float(sum(r.reached for r in runs)), "time": sum(r.time for r in runs) / len(runs),
            "d_min": sum(r.d_min for r in runs) / len(runs)}
    if plot is not None:
        from imitgp.sim.render import render_tracks

        render_tracks(evaluator.sim.world, runs, plot, title=f"{program.name} in {world_name}")
    if as_json:
        print(json.dumps({"program": str(program), "world": world_name, "size": list(size),
                          "courses": [r.to_json() for r in runs], "mean": mean,
                          "plot": str(plot) if plot else None}, indent=2))
        return
    print(f"{program} driven in {world_name} ({len(runs)} course{'s' if len(runs) != 1 else ''}, "
          f"camera {size[0]}x{size[1]})")
    print(score_table(rows + [("mean", "", mean)], ("G", "C", "reached", "time", "d_min"), first="course"))
    print("G, C: formula (2) (s); reached: 1 when the goal was reached; time: s driven; d_min: closest to the goal, m"
          + (f"; trajectories in {plot}" if plot else ""))
