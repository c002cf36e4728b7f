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
    seed: Annotated[int | None, typer.Option(help="Override the recipe's random seed.",
                                                show_default=False)] = None,
    workers: Annotated[int | None, typer.Option(
        help="Worker processes (0: all cores). Default: the recipe's.", show_default=False)] = None,
    resume: Annotated[Path | None, typer.Option(
        help="Continue a stopped run from its checkpoint (same recipe and seed).", show_default=False)] = None,
    set_: Annotated[list[str] | None, typer.Option(
        "--set", help="Override a recipe value, TABLE.KEY=VALUE (a TOML value), e.g. --set learning.folds=0 "
                      "--set evolution.generations=10; repeatable (give the same ones to --resume).",
        show_default=False)] = None,
) -> None:
    """Evolve controllers by imitation with grammar-guided GP and NSGA-II islands.

    Writes the run directory: recipe.toml, run.json, history.parquet, checkpoint.json
    (every generation), front.json and best.json (the selected controller). Ctrl-C
    (or SIGTERM) stops after checkpointing; --resume continues to exactly the same end.
    """
    import signal

    from rich.console import Console
    from rich.live import Live
    from rich.table import Table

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
        table.add_column("best F (cm/s)", justify="right")
        table.add_column("best Y (deg/s)", justify="right")
        for i, (f, y) in enumerate(report.best):
            table.add_row(str(i), f"{f:.1f}", f"{y:.1f}")
        extra = f"front {report.front_size}" + (f", best validation {report.validation:.1f}"
                                                if report.validation is not None else "")
        if report.baselines:
            b = report.baselines
            extra += (f"; to beat on {b['set']}: constant F/Y {b['constant']['F']:.1f}/{b['constant']['Y']:.1f},"
                      f" ridge {b['ridge']['F']:.1f}/{b['ridge']['Y']:.1f}")
        if live is not None:
            from rich.console import Group
            from rich.text import Text

            live.update(Group(table, Text(extra + ("  (migrated)" if report.migrated else ""))), refresh=True)
        else:
            bests = " ".join(f"{f:.1f}/{y:.1f}" for f, y in report.best)
            info(f"gen {report.generation}/{report.generations} F/Y per island {bests}; {extra}; "
                 f"{report.evaluations_per_s:.1f} evals/s; left {_format_seconds(report.seconds_left)}")

    from imitgp.evolve.recipe import parse_override

    overrides: dict = {}
    for text in set_ or []:
        section, key, value = parse_override(text)
        overrides.setdefault("" if section == "recipe" else section, {})[key] = value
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
    """The end of a run: best.json on every set beside the baselines fitted on the training clips."""
    objectives = best["objectives"]
    baselines = run_info.get("baselines") or {}
    learning = run_info.get("learning") or {}
    folds = learning.get("folds", 0) if (learning.get("coefficients") or learning.get("scaling")) else 0
    rows = [("train", "evolved" + ("*" if folds >= 2 else ""), objectives)]
    rows += [("train", name, scores) for name, scores in (baselines.get("train") or {}).items()]
    for which in ("validation", "test"):
        if objectives.get(which):
            rows.append((which, "evolved", objectives[which]))
            rows += [(which, name, scores) for name, scores in (baselines.get(which) or {}).items()]
    lines = [f"done: {run_dir}/best.json ({objectives['size']} nodes; rotation {run_info.get('rotation', '?')})",
             score_table(rows)]
    if folds >= 2:
        lines.append(f"* out of fold: each training clip predicted by the fit on the others ({folds} folds)")
    lines.append("F, Y: formula (3) per clip, mean over clips; RMSE: per frame, pooled. constant: training "
                 "means; ridge: ridge regression on downsampled pixels (docs/learning.md)")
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
    per_clip: Annotated[bool, typer.Option("--per-clip", help="Also list every clip's scores.")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON for scripts.")] = False,
) -> None:
    """Score a program by imitation: F, Y (formula 3) and per-frame RMSE, beside the baselines.

    Frames are resized to the camera the program was evolved for (filter sizes are in
    pixels of that camera). The program runs as stored: its fitted coefficients,
    scaling and command limits. The constant predictor and ridge behaviour cloning are
    fitted on the run's training clips and scored on the same clips, in the same units.
    """
    from imitgp.evaluate.scoring import baselines_for, finite, program_data, score, score_live
    from imitgp.program.tree import Program

    rotation = RotationSource(rotation).value
    loaded = Program.load(program)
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
    from imitgp.evaluate.context import rotation_source

    used = sorted({rotation_source(c, rotation) for c in data.clips})
    fitted, why_not = baselines_for(program, loaded, data.groups) if baselines else ({}, "--no-baselines")
    if as_json:
        out = {"program": str(program), "dataset": str(data.path), "rotation": "/".join(used),
               "interpreter": "streaming" if live else "batched", "faults": faults,
               "sets": {name: {**{k: finite(v) if isinstance(v, float) else v for k, v in r.to_json().items()
                                  if k != "program"}, "baselines": {b: {k: finite(v) for k, v in s.items()}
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
            for s in result.clips:
                print(f"{s.clip:<{width}}  {s.frames:>6}  {s.F:9.2f}  {s.Y:9.2f}  {s.rmse_forward:9.2f}  "
                      f"{s.rmse_yaw:9.2f}")
    rows = []
    for name, result in results.items():
        rows.append((name, "evolved", {"F": result.F, "Y": result.Y, "rmse_forward": result.rmse_forward,
                                       "rmse_yaw": result.rmse_yaw}))
        rows += [(name, b, s) for b, s in fitted.get(name, {}).items()]
    print(score_table(rows))
    print("F, Y: formula (3) per clip, mean over clips (cm/s, deg/s); RMSE: per frame, pooled"
          + (f"; baselines left out: {why_not}" if why_not else "; baselines fitted on the run's training clips"))
    invalid = [(name, r.error) for name, r in results.items() if not r.valid]
    if invalid:
        from imitgp.errors import EvaluationError

        raise EvaluationError(f"the program is invalid on the {invalid[0][0]} clips: {invalid[0][1]}")
