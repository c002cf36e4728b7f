"""The ``imitgp`` entry point: the typer app, ``--version``, and error mapping.

Exit codes: 0 success; 2 a user's mistake (an :class:`~imitgp.errors.ImitgpError`
or a bad option), shown as one line on stderr; 1 an internal failure (the
traceback is shown with ``IMITGP_DEBUG=1``); 130 interrupted.
"""

from __future__ import annotations

import os
import sys
import warnings
from typing import Annotated

import typer

from imitgp import __version__
from imitgp.cli import datasets, drive, evolve, inspect, programs, record, report, sim
from imitgp.errors import ImitgpError, RunInterrupted

app = typer.Typer(
    name="imitgp",
    help=(
        "Learn readable vision controllers for mobile robots by imitation.\n\n"
        "Record a teleoperated run (video + command log, ROS bag, Donkeycar tub, or the "
        "built-in simulator) into an MCAP dataset, then evolve, inspect and run controllers."
    ),
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode="rich",
    context_settings={"help_option_names": ["-h", "--help"]},
)
app.command(name="evolve")(evolve.evolve)
app.command(name="eval")(evolve.evaluate)
app.command(name="inspect")(inspect.inspect)
app.command(name="report")(report.report)
app.command(name="record")(record.record)
app.command(name="drive")(drive.drive)
app.command(name="show")(programs.show)
app.command(name="primitives")(programs.primitives)
app.add_typer(datasets.app, name="datasets")
app.add_typer(sim.app, name="sim")


def _version(value: bool) -> None:
    if value:
        print(f"imitgp {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[
        bool | None,
        typer.Option("--version", callback=_version, is_eager=True, help="Print the version and exit."),
    ] = None,
) -> None:
    """imitgp: grammar-guided GP of vision controllers, after Barate & Manzanera 2009."""


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    print(f"imitgp: warning: {message}", file=sys.stderr)


def main() -> None:
    """Console-script entry point."""
    debug = os.environ.get("IMITGP_DEBUG") == "1"
    if not debug:
        warnings.showwarning = _show_warning
    try:
        app()
    except RunInterrupted as stopped:
        print(f"imitgp: {stopped}", file=sys.stderr)
        sys.exit(130)
    except ImitgpError as error:
        if debug:
            raise
        print(f"imitgp: error: {error}", file=sys.stderr)
        sys.exit(2)
    except KeyboardInterrupt:
        print("imitgp: interrupted", file=sys.stderr)
        sys.exit(130)
    except Exception as error:
        if debug:
            raise
        print(f"imitgp: internal error: {type(error).__name__}: {error} "
              "(run with IMITGP_DEBUG=1 for the traceback, and please report it)", file=sys.stderr)
        sys.exit(1)


if __name__ == "__main__":
    main()
