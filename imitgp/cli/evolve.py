"""``imitgp evolve`` and ``imitgp eval``: run an experiment, score a program."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Annotated

import typer

from imitgp.cli._console import info


def _number(value: float | None) -> str:
    return "failed" if value is None else f"{value:.1f}"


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
) -> None:
    """Evolve controllers by imitation with grammar-guided GP and NSGA-II islands.

    Writes the run directory: recipe.toml, run.json, history.parquet, checkpoint.json
    (every generation), front.json and best.json (the selected controller). Ctrl-C
    (or SIGTERM) stops after checkpointing; --resume continues to exactly the same end.
    """
    from rich.console import Console
    from rich.live import Live
    from rich.table import Table

    from imitgp.evolve.run import GenerationReport
    from imitgp.evolve.run import evolve as run_evolve

    import signal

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
        if live is not None:
            from rich.console import Group
            from rich.text import Text

            live.update(Group(table, Text(extra + ("  (migrated)" if report.migrated else ""))), refresh=True)
        else:
            bests = " ".join(f"{f:.1f}/{y:.1f}" for f, y in report.best)
            info(f"gen {report.generation}/{report.generations} F/Y per island {bests}; {extra}; "
                 f"{report.evaluations_per_s:.1f} evals/s; left {_format_seconds(report.seconds_left)}")

    if live is not None:
        live.start()
    try:
        run_dir = run_evolve(recipe, out=out, seed=seed, workers=workers, resume=resume, progress=show)
    finally:
        if live is not None:
            live.stop()
    best = json.loads((run_dir / "best.json").read_text())
    objectives = best["objectives"]
    validation = objectives.get("validation")
    info(f"done: {run_dir}/best.json  F {objectives['F']:.1f} cm/s, Y {objectives['Y']:.1f} deg/s"
         + (f" (validation F {_number(validation['F'])}, Y {_number(validation['Y'])})" if validation else "")
         + f", {objectives['size']} nodes")


def evaluate(
    program: Annotated[Path, typer.Argument(help="A program JSON (e.g. runs/x/best.json).", show_default=False)],
    dataset: Annotated[Path | None, typer.Option(
        help="The dataset to score on. Default: the one in the program's provenance.",
        show_default=False)] = None,
    clips: Annotated[str | None, typer.Option(
        help="Comma-separated clip names (default: all).", show_default=False)] = None,
    clip_seconds: Annotated[float, typer.Option(
        help="Cut the clips into pieces of this length first (0: as stored).")] = 0.0,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON for scripts.")] = False,
) -> None:
    """Score a program by imitation: F, Y (formula 3) and per-frame RMSE per clip and overall.

    Frames are resized to the camera the program was evolved for (filter sizes are in
    pixels of that camera).
    """
    from imitgp.data.reader import Dataset
    from imitgp.errors import DatasetError
    from imitgp.evaluate.executor import available_clips
    from imitgp.evaluate.fitness import ImitationFitness
    from imitgp.program.tree import Program

    loaded = Program.load(program)
    path = dataset or (Path(loaded.provenance["dataset"]) if loaded.provenance.get("dataset") else None)
    if path is None:
        raise DatasetError(f"{program}: records no dataset; give one with --dataset")
    size = (int(loaded.camera["width"]), int(loaded.camera["height"])) if loaded.camera else None
    with Dataset.open(path) as ds:
        infos = {c.name: c for c in available_clips(ds, clip_seconds)}
        names = clips.split(",") if clips else list(infos)
        for name in names:
            if name not in infos:
                raise DatasetError(f"{path}: no clip named {name!r}; clips are "
                                   f"{', '.join(list(infos)[:10])}{' ...' if len(infos) > 10 else ''}")
        data = [ds.clip(infos[n], size=size) for n in names]
    result = ImitationFitness(data)(loaded)
    if as_json:
        print(json.dumps({"program": str(program), "dataset": str(path), **result.to_json()}, indent=2))
        return
    if not result.valid:
        print(f"invalid program: {result.error}", file=sys.stderr)
    width = max(len(n) for n in names)
    print(f"{'clip':<{width}}  {'frames':>6}  {'F':>9}  {'Y':>9}  {'RMSE fwd':>9}  {'RMSE yaw':>9}")
    for score in result.clips:
        print(f"{score.clip:<{width}}  {score.frames:>6}  {score.F:9.2f}  {score.Y:9.2f}  "
              f"{score.rmse_forward:9.2f}  {score.rmse_yaw:9.2f}")
    print(f"{'mean':<{width}}  {sum(s.frames for s in result.clips):>6}  {result.F:9.2f}  {result.Y:9.2f}  "
          f"{result.rmse_forward:9.2f}  {result.rmse_yaw:9.2f}")
    print("(F, Y: formula 3 per clip, in cm/s and deg/s; RMSE: per frame)")
