"""The ``imitgp`` entry point: the typer app, ``--version``, and error mapping.

Exit codes: 0 success; 2 a user's mistake (an :class:`~imitgp.errors.ImitgpError`
or a bad option), shown as one line on stderr; 1 an internal failure (the
traceback is shown with ``IMITGP_DEBUG=1``); 130 interrupted.
"""

from __future__ import annotations

import os
import signal
import sys
import warnings
from typing import Annotated

import typer

from imitgp import __version__
from imitgp.cli import datasets, drive, evolve, history, inspect, programs, record, report, sim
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
app.command(name="history")(history.history)
app.command(name="record")(record.record)
app.command(name="drive")(drive.drive)
app.command(name="show")(programs.show)
app.command(name="primitives")(programs.primitives)
app.command(name="grammars")(programs.grammars)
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


def _one_line(error: BaseException) -> str:
    """A message on one line (a library's may hold a few)."""
    return " ".join(str(error).split())


class Terminated(KeyboardInterrupt):
    """SIGTERM (a scheduler, ``kill``): unwinds like Ctrl-C, so partial outputs are removed."""


_TERMINATED: list[bool] = []  # set by SIGTERM: typer returns 130 for any interrupt


def _terminate(signum, frame) -> None:
    _TERMINATED.append(True)
    raise Terminated()


def _interrupted() -> None:
    if _TERMINATED:
        print("imitgp: interrupted (SIGTERM); partial outputs removed", file=sys.stderr)
        sys.exit(143)
    print("imitgp: interrupted; partial outputs removed", file=sys.stderr)
    sys.exit(130)


def main() -> None:
    """Console-script entry point: every failure becomes one line on stderr and an exit code."""
    from typer.exceptions import TyperException

    debug = os.environ.get("IMITGP_DEBUG") == "1"
    if not debug:
        warnings.showwarning = _show_warning
    signal.signal(signal.SIGTERM, _terminate)  # evolve installs its own (checkpoint first)
    try:
        code = app(standalone_mode=False)
    except RunInterrupted as stopped:
        print(f"imitgp: {stopped}", file=sys.stderr)
        sys.exit(130)
    except ImitgpError as error:
        if debug:
            raise
        print(f"imitgp: error: {_one_line(error)}", file=sys.stderr)
        sys.exit(2)
    except TyperException as error:  # a bad option or argument: one line, not a usage box
        if debug:
            raise
        if type(error).__name__ == "NoArgsIsHelpError":  # the help is shown already
            sys.exit(0)
        context = getattr(error, "ctx", None)
        hint = f" (see {context.command_path} --help)" if context is not None else ""
        message = " ".join(error.format_message().split())
        print(f"imitgp: error: {message}{hint}", file=sys.stderr)
        sys.exit(getattr(error, "exit_code", 2))
    except (KeyboardInterrupt, typer.Abort):  # outside the command (typer returns 130 inside)
        _interrupted()
    except OSError as error:  # a full disk, a permission, a folder that is a file: name the path
        if debug:
            raise
        where = f"{error.filename}: " if error.filename else ""
        print(f"imitgp: error: {where}{error.strerror or error}", file=sys.stderr)
        sys.exit(2)
    except MemoryError:
        print("imitgp: error: out of memory (try smaller frames, fewer clips or a smaller population)",
              file=sys.stderr)
        sys.exit(1)
    except Exception as error:
        if debug:
            raise
        print(f"imitgp: internal error: {type(error).__name__}: {error} "
              "(run with IMITGP_DEBUG=1 for the traceback, and please report it)", file=sys.stderr)
        sys.exit(1)
    if code == 130:  # typer's answer to an interrupt in a command, which unwound it already
        _interrupted()
    sys.exit(code if isinstance(code, int) else 0)


if __name__ == "__main__":
    main()
