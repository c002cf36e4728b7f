"""``imitgp history``: a run's ``history.parquet`` as a table on the terminal, or as CSV.

For a user without pandas (or any Parquet reader). The run directory is read through
:mod:`imitgp.evolve.rundir`; this module only lays out what it returns.
"""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path
from typing import Annotated

import typer

from imitgp.cli._console import info

_STDOUT = Path("-")


def _cell(value: float) -> str:
    return f"{value:.2f}" if math.isfinite(value) else "-"


def _phase_table(record, phase) -> list[str]:
    """One phase: per generation, evaluations, failures, best objectives on train and validation."""
    import numpy as np

    from imitgp.evolve.rundir import ALL_ISLANDS, VALIDATION

    h = record.history
    names = phase.objectives
    curves = record.curves(phase.index)
    columns = ["generation", "evaluations", "failed", *(f"{n} train" for n in names),
               *(f"{n} valid." for n in names)]
    widths = [max(len(c), 8) for c in columns]
    lines = [f"phase {phase.index}: {phase.evaluation} ({', '.join(names)})",
             "  ".join(f"{c:>{w}}" for c, w in zip(columns, widths))]
    train = (h["phase"] == phase.index) & (h["set"] != VALIDATION)
    for k, generation in enumerate(curves.generations):
        rows = train & (h["generation"] == generation)
        values = np.stack([h[n][rows] for n in names], axis=1)
        errors = np.fromiter((bool(e) for e in h["error"][rows]), bool, int(rows.sum()))
        failed = int((~np.isfinite(values).all(axis=1) | errors).sum())
        cells = [str(int(generation)), str(int(rows.sum())), str(failed),
                 *(_cell(float(curves.best[n][ALL_ISLANDS][k])) for n in names),
                 *(_cell(float(curves.validation[n][k])) for n in names)]
        lines.append("  ".join(f"{c:>{w}}" for c, w in zip(cells, widths)))
    return lines


def _summary(run_dir: Path) -> str:
    from imitgp.evolve.rundir import load_run

    record = load_run(run_dir)
    rows = len(record.history["generation"])
    phases = len(record.phases)
    lines = [(f"{run_dir}: {record.evaluations} evaluations, {rows - record.evaluations} validation scores, "
              f"{phases} phase{'s' if phases != 1 else ''}"),
             "OBJ train: the lowest evaluated up to that generation; failed: evaluations without a finite score;",
             "OBJ valid.: the lowest on the validation set among the members of the front then"]
    for phase in record.phases:
        lines += ["", *_phase_table(record, phase)]
    return "\n".join(lines)


def _write_csv(history: dict, target: Path) -> None:
    """Every row and column as CSV, to ``target`` (atomically) or to stdout for ``-``."""
    import pyarrow as pa
    import pyarrow.csv as pa_csv

    from imitgp._files import atomic_write_with

    table = pa.table({name: pa.array(values) for name, values in history.items()})
    if target == _STDOUT:
        sys.stdout.flush()
        try:
            pa_csv.write_csv(table, sys.stdout.buffer)
            sys.stdout.buffer.flush()
        except BrokenPipeError:  # the reader stopped early (| head): not an error
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    else:
        atomic_write_with(target, lambda partial: pa_csv.write_csv(table, str(partial)))


def history(
    run_dir: Annotated[Path, typer.Argument(help="The run directory (imitgp evolve --out DIR).",
                                            show_default=False)],
    csv: Annotated[Path | None, typer.Option(
        help="Write every row and column of history.parquet as CSV to this file ('-': standard "
             "output) instead of the summary.", show_default=False)] = None,
    force: Annotated[bool, typer.Option("--force", "-f", help="Overwrite the --csv file if it exists.")] = False,
) -> None:
    """Show a run's history: per phase and generation, the evaluations, how many failed, and the
    best value of each objective on the training and validation sets.

    history.parquet holds one row per evaluated individual (set = train) and per front member
    scored on the validation set (set = validation); --csv writes all of it (docs/evolution.md).

    Examples:

      imitgp history runs/corridor

      imitgp history runs/corridor --csv corridor-history.csv

      imitgp history runs/corridor --csv - | head
    """
    from imitgp.errors import ImitgpError
    from imitgp.evolve.rundir import history_file, read_history

    path = history_file(run_dir)
    if csv is None:
        print(_summary(run_dir))
        return
    if csv != _STDOUT and csv.exists() and not force:
        raise ImitgpError(f"{csv}: exists already; use --force to overwrite it")
    table = read_history(path)
    _write_csv(table, csv)
    if csv != _STDOUT:
        info(f"wrote {csv}: {len(table['generation'])} rows, {len(table)} columns")
