"""``imitgp report``: a run's pictures and ``report.md`` (and its Rerun view), no viewer needed."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from imitgp.cli._console import info


def report(
    run_dir: Annotated[Path, typer.Argument(help="The run directory (imitgp evolve --out DIR).",
                                            show_default=False)],
    out: Annotated[Path | None, typer.Option(
        "--out", "-o", help="Where to write the report. Default: RUN_DIR/report.", show_default=False)] = None,
    clips: Annotated[int, typer.Option(
        min=0, help="Plot best.json's commands on this many clips (test, then validation clips first); "
                    "0 leaves them out (when the dataset is not at hand).")] = 3,
    rrd: Annotated[bool, typer.Option(
        "--rrd", rich_help_panel="Viewer",
        help="Also write the run's Rerun view (fronts, objectives, best program per generation) "
             "to OUT/run.rrd.")] = False,
    spawn: Annotated[bool, typer.Option(
        "--rerun", rich_help_panel="Viewer", help="Also show the run's Rerun view in a spawned viewer.")] = False,
) -> None:
    """Write a run's report: Pareto fronts by generation, objective curves, recorded vs evolved
    commands of best.json (PNG), and report.md with the run's facts and the best tree.

    F and Y are formula (3)'s errors, in cm/s and deg/s (docs/report.md).

    Examples:

      imitgp report runs/corridor

      imitgp report runs/corridor -o /tmp/corridor-report --clips 5 --rrd
    """
    from imitgp.view.report import write_report

    written = write_report(run_dir, out, clips=clips)
    target = written.markdown.parent
    info(f"wrote {written.markdown} and {len(written.pictures)} pictures "
         f"({', '.join(p.name for p in written.pictures.values())})")
    if rrd or spawn:
        from imitgp.view._display import start_viewer, without_viewer
        from imitgp.view.rerun_run import inspect_run

        fallback = start_viewer() if spawn else None  # no viewer window: write OUT/run.rrd instead
        saved = inspect_run(run_dir, save=target / "run.rrd" if rrd or fallback is not None else None,
                            spawn=spawn and fallback is None)
        if fallback is not None:
            info(without_viewer(fallback, rrd=saved))
        elif saved is not None:
            info(f"wrote {saved} ({saved.stat().st_size / 1e6:.1f} MB): open it with `rerun {saved}`")
