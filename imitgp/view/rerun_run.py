"""A whole run in Rerun: Pareto fronts and objectives on a ``generation`` timeline (DESIGN.md "Viewing").

Read from the run directory (:func:`imitgp.view.report.load_run`); the fronts are
reconstructed from ``history.parquet`` as that module's docstring says.

Entity layout (timeline ``generation``, a sequence from 0):

``run/front/island_<i>``
    island i's Pareto front at the generation, ``Points2D``;
``run/front/all``, ``run/front/all/line``
    the all-island front, points and its staircase (the boundary of what it dominates);
``run/front/best``
    the lowest-Y individual so far (a larger point);
``run/evaluated/island_<i>``
    the individuals evaluated on island i *at* the generation (small, faint);
``run/front/axes``
    static: the axes, decade ticks labelled in cm/s (F) and deg/s (Y);
``run/objectives/best_F/<series>``, ``run/objectives/best_Y/<series>``
    ``Scalars``: the lowest F (cm/s) and Y (deg/s) evaluated so far, series ``island_<i>``,
    ``all``, and ``validation`` (the front's best on the validation clips);
``run/objectives/median_F/island_<i>``, ``run/objectives/median_Y/island_<i>``
    the median over the individuals evaluated at the generation;
``run/best``
    ``TextDocument`` (markdown) per generation: the lowest-Y individual so far: hash,
    F, Y, size, where and when it was evaluated, its validation score, and its tree when
    the program is still known (the run directory keeps programs of the last generation
    only: checkpoint, front and best JSON);
``run/selected``, ``run/summary``
    static: ``best.json``'s tree and objectives; the run's facts;
``world/...``
    reserved for simulated trajectories (not logged yet).

Positions in the front views: with ``scale="log"`` (the default) a point is
``(log10 F, -log10 Y)``, so the view reads like a log-log plot with Y upwards
(Rerun's 2D views point y down); with ``scale="linear"``, ``(F, -Y)``. Each point's label
(shown on hover) gives F, Y, size and hash.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from imitgp.errors import ImitgpError
from imitgp.view.report import ALL_ISLANDS, Front, RunRecord, load_run

if TYPE_CHECKING:
    import rerun as rr
    import rerun.blueprint as rrb

__all__ = [
    "BEST",
    "EVALUATED",
    "FRONT",
    "GENERATION",
    "OBJECTIVES",
    "RUN_SUMMARY",
    "SELECTED",
    "WORLD",
    "front_entity",
    "front_positions",
    "inspect_run",
    "log_run",
    "run_blueprint",
]

GENERATION = "generation"
FRONT = "run/front"
EVALUATED = "run/evaluated"
OBJECTIVES = "run/objectives"
BEST = "run/best"
SELECTED = "run/selected"
RUN_SUMMARY = "run/summary"
WORLD = "world"  # reserved for simulated trajectories
ALL_COLOR = (255, 255, 255)
BEST_COLOR = (255, 127, 14)
VALIDATION_COLOR = (230, 40, 40)
ISLAND_COLORS = [(31, 119, 180), (44, 160, 44), (148, 103, 189), (23, 190, 207), (188, 189, 34),
                 (227, 119, 194), (140, 86, 75), (127, 127, 127)]
_FLOOR = 1e-3  # F or Y at or below this is drawn at it on log axes


def _rerun() -> Any:
    try:
        import rerun
    except ImportError:
        raise ImitgpError("the viewer needs rerun-sdk: pip install 'imitgp[viewer]'") from None
    return rerun


def front_entity(island: int) -> str:
    """``run/front/island_<i>``, or ``run/front/all`` for :data:`ALL_ISLANDS`."""
    return f"{FRONT}/all" if island == ALL_ISLANDS else f"{FRONT}/island_{island}"


def _island_color(island: int) -> tuple[int, int, int]:
    return ISLAND_COLORS[island % len(ISLAND_COLORS)]


def front_positions(F: np.ndarray, Y: np.ndarray, scale: str = "log") -> np.ndarray:
    """View coordinates of (F, Y) points: ``(log10 F, -log10 Y)`` or ``(F, -Y)``."""
    F, Y = np.asarray(F, np.float64), np.asarray(Y, np.float64)
    if scale == "log":
        return np.stack([np.log10(np.maximum(F, _FLOOR)), -np.log10(np.maximum(Y, _FLOOR))], axis=1)
    if scale == "linear":
        return np.stack([F, -Y], axis=1)
    raise ValueError(f"scale must be 'log' or 'linear', got {scale!r}")


def _labels(front: Front) -> list[str]:
    return [f"F {f:.4g} cm/s, Y {y:.4g} deg/s, size {s}, gen {b}, {h[:8]}"
            for f, y, s, b, h in zip(front.F, front.Y, front.size, front.born, front.hashes)]


def _staircase(positions: np.ndarray) -> np.ndarray:
    """The boundary of what a front (sorted by F) dominates: right, then down the page."""
    if len(positions) < 2:
        return positions
    points = [positions[0]]
    for previous, current in itertools.pairwise(positions):
        points += [np.array([current[0], previous[1]]), current]
    return np.asarray(points)


def _log_axes(rr: Any, record: RunRecord, scale: str, recording: Any) -> None:
    """Static axes and ticks around every front point of the run."""
    everything = [f for island in [ALL_ISLANDS, *record.islands] for f in record.fronts(island) if len(f)]
    if not everything:
        return
    F = np.concatenate([f.F for f in everything])
    Y = np.concatenate([f.Y for f in everything])
    if scale == "log":
        lo_x, hi_x = math.floor(np.log10(max(F.min(), _FLOOR))), math.ceil(np.log10(max(F.max(), _FLOOR)))
        lo_y, hi_y = math.floor(np.log10(max(Y.min(), _FLOOR))), math.ceil(np.log10(max(Y.max(), _FLOOR)))
        hi_x, hi_y = max(hi_x, lo_x + 1), max(hi_y, lo_y + 1)
        x_ticks = [(float(k), f"{10.0 ** k:g}") for k in range(lo_x, hi_x + 1)]
        y_ticks = [(float(k), f"{10.0 ** k:g}") for k in range(lo_y, hi_y + 1)]
        x0, x1, y0, y1 = float(lo_x), float(hi_x), float(lo_y), float(hi_y)
    else:
        x1, y1 = float(F.max()) * 1.05 or 1.0, float(Y.max()) * 1.05 or 1.0
        x0 = y0 = 0.0
        x_ticks = [(float(v), f"{v:.3g}") for v in np.linspace(0, x1, 5)]
        y_ticks = [(float(v), f"{v:.3g}") for v in np.linspace(0, y1, 5)]
    tick = 0.02 * max(x1 - x0, y1 - y0)
    strips = [[(x0, -y0), (x1, -y0)], [(x0, -y0), (x0, -y1)]]
    strips += [[(x, -y0), (x, -y0 + tick)] for x, _ in x_ticks]
    strips += [[(x0, -y), (x0 - tick, -y)] for y, _ in y_ticks]
    rr.log(f"{FRONT}/axes", rr.LineStrips2D(strips, colors=[(140, 140, 140)], radii=[tick * 0.08]),
           static=True, recording=recording)
    rr.log(f"{FRONT}/axes/ticks", rr.Points2D(
        [(x, -y0 + 2.5 * tick) for x, _ in x_ticks] + [(x0 - 2.5 * tick, -y) for y, _ in y_ticks]
        + [((x0 + x1) / 2, -y0 + 5 * tick), (x0 - 6 * tick, -(y0 + y1) / 2)],
        labels=[t for _, t in x_ticks] + [t for _, t in y_ticks]
        + [f"F: forward error (cm/s){', log' if scale == 'log' else ''}",
           f"Y: yaw error (deg/s){', log' if scale == 'log' else ''}"],
        radii=[tick * 0.01], colors=[(200, 200, 200)], show_labels=True), static=True, recording=recording)


def _log_front(rr: Any, entity: str, front: Front, scale: str, color: Sequence[int], radius: float,
               recording: Any, line: bool = False) -> None:
    positions = front_positions(front.F, front.Y, scale) if len(front) else np.zeros((0, 2))
    rr.log(entity, rr.Points2D(positions, colors=[color], radii=[radius], labels=_labels(front),
                               show_labels=False), recording=recording)
    if line:
        rr.log(f"{entity}/line", rr.LineStrips2D([_staircase(positions)] if len(positions) else [],
                                                 colors=[color], radii=[radius * 0.25]), recording=recording)


def _number(value: float | None) -> str:
    return "—" if value is None or not math.isfinite(value) else f"{value:.4g}"


def _best_text(record: RunRecord, best: Any, generation: int) -> str:
    if best is None:
        return f"# Generation {generation}\n\nNo program evaluated successfully yet."
    where = "all islands" if best.island == ALL_ISLANDS else f"island {best.island}"
    lines = [f"# Generation {generation}: the lowest Y so far", "",
             "| | F (cm/s) | Y (deg/s) |", "|---|---:|---:|",
             f"| train clips | {_number(best.F)} | {_number(best.Y)} |"]
    if best.validation is not None:
        lines.append(f"| validation clips | {_number(best.validation[0])} | {_number(best.validation[1])} |")
    lines += ["", f"hash `{best.hash}`, {best.size} nodes, evaluated at generation {best.born} on {where}."]
    program = record.programs.get(best.hash)
    if program is not None:
        chosen = record.best is not None and record.best.hash == best.hash
        lines += ["", "This is `best.json`." if chosen else "", "```text", program.pretty(), "```"]
    else:
        lines += ["", ("(Its tree is not kept: the run directory holds the programs of the last "
                      "generation only.)")]
    return "\n".join(lines)


def _summary_text(record: RunRecord) -> str:
    from imitgp.view.report import _facts

    lines = ["# Run", "", "| | |", "|---|---|"] + [f"| {k} | {v} |" for k, v in _facts(record)]
    lines += ["", ("Fronts: the non-dominated (F, Y) of the individuals evaluated up to each generation, "
                  "per island (programs count on the island that first evaluated them) and over all "
                  "islands. Positions are (log10 F, -log10 Y) in the log view: lower left is better.")]
    return "\n".join(lines)


def _selected_text(record: RunRecord) -> str:
    best = record.best
    if best is None:
        return "# best.json\n\nNot written yet: the run has not finished."
    objectives = dict(best.objectives)
    validation = objectives.get("validation") or {}
    lines = ["# best.json (the selected controller)", "", "| | F (cm/s) | Y (deg/s) |", "|---|---:|---:|",
             f"| train clips | {_number(objectives.get('F'))} | {_number(objectives.get('Y'))} |"]
    if validation:
        lines.append(f"| validation clips | {_number(validation.get('F'))} | {_number(validation.get('Y'))} |")
    lines += ["", (f"{best.size} nodes, depth {best.depth}, hash `{best.hash}`, generation "
                  f"{best.provenance.get('generation', '—')}"), "", "```text", best.pretty(), "```"]
    return "\n".join(lines)


def _series_styles(rr: Any, record: RunRecord, recording: Any) -> None:
    for quantity, unit in (("F", "cm/s"), ("Y", "deg/s")):
        for island in record.islands:
            rr.log(f"{OBJECTIVES}/best_{quantity}/island_{island}", rr.SeriesLines(
                names=f"island {island} best {quantity} ({unit})", colors=_island_color(island), widths=1.5),
                static=True, recording=recording)
            rr.log(f"{OBJECTIVES}/median_{quantity}/island_{island}", rr.SeriesLines(
                names=f"island {island} median {quantity} ({unit})", colors=_island_color(island), widths=1.5),
                static=True, recording=recording)
        rr.log(f"{OBJECTIVES}/best_{quantity}/all", rr.SeriesLines(
            names=f"all islands best {quantity} ({unit})", colors=ALL_COLOR, widths=3.0),
            static=True, recording=recording)
        rr.log(f"{OBJECTIVES}/best_{quantity}/validation", rr.SeriesLines(
            names=f"validation best {quantity} ({unit})", colors=VALIDATION_COLOR, widths=2.0),
            static=True, recording=recording)


def _send(rr: Any, entity: str, generations: np.ndarray, values: np.ndarray, recording: Any) -> None:
    keep = np.isfinite(values)
    if not keep.any():
        return
    rr.send_columns(entity, indexes=[rr.TimeColumn(GENERATION, sequence=generations[keep])],
                    columns=rr.Scalars.columns(scalars=values[keep]), recording=recording)


def log_run(run_dir: str | Path | RunRecord, recording: rr.RecordingStream | None = None, *,
            scale: str = "log") -> RunRecord:
    """Log a run's fronts, objectives and best programs on the ``generation`` timeline.

    Parameters
    ----------
    run_dir : path-like or RunRecord
        A run directory (``imitgp evolve --out DIR``), or one already read.
    recording : rerun.RecordingStream, optional
        Where to log; the global recording when None.
    scale : {'log', 'linear'}
        How F and Y map to the front views' coordinates (see the module's notes).

    Returns
    -------
    RunRecord
        The run as read.

    Raises
    ------
    RecipeError
        Not a run directory, or its files are damaged.
    """
    if scale not in ("log", "linear"):
        raise ValueError(f"scale must be 'log' or 'linear', got {scale!r}")
    rr = _rerun()
    record = run_dir if isinstance(run_dir, RunRecord) else load_run(run_dir)
    h = record.history
    gens = record.generations
    rr.log(RUN_SUMMARY, rr.TextDocument(_summary_text(record), media_type=rr.MediaType.MARKDOWN), static=True,
           recording=recording)
    rr.log(SELECTED, rr.TextDocument(_selected_text(record), media_type=rr.MediaType.MARKDOWN), static=True,
           recording=recording)
    _log_axes(rr, record, scale, recording)
    radius = 0.012 if scale == "log" else None
    if radius is None:
        spread = [f.F.max() for f in record.fronts() if len(f)]
        radius = 0.006 * (max(spread) if spread else 1.0)
    fronts = {island: record.fronts(island) for island in [ALL_ISLANDS, *record.islands]}
    train = h["set"] != "validation"
    best_by_generation = record.best_by_generation()
    for g in gens:
        rr.set_time(GENERATION, sequence=int(g), recording=recording)
        for island in record.islands:
            _log_front(rr, front_entity(island), fronts[island][g], scale, _island_color(island), radius, recording)
            at = train & (h["island"] == island) & (h["generation"] == g) & np.isfinite(h["F"]) & np.isfinite(h["Y"])
            color = (*_island_color(island), 90)
            rr.log(f"{EVALUATED}/island_{island}", rr.Points2D(
                front_positions(h["F"][at], h["Y"][at], scale), colors=[color], radii=[radius * 0.5]),
                recording=recording)
        _log_front(rr, front_entity(ALL_ISLANDS), fronts[ALL_ISLANDS][g], scale, ALL_COLOR, radius * 1.4,
                   recording, line=True)
        best = best_by_generation[g]
        if best is not None:
            rr.log(f"{FRONT}/best", rr.Points2D(front_positions([best.F], [best.Y], scale), colors=[BEST_COLOR],
                                                radii=[radius * 2.2], labels=[f"lowest Y: {best.Y:.4g} deg/s"],
                                                show_labels=False), recording=recording)
        rr.log(BEST, rr.TextDocument(_best_text(record, best, int(g)), media_type=rr.MediaType.MARKDOWN),
               recording=recording)
    _series_styles(rr, record, recording)
    curves = record.curves()
    for quantity, best_values, medians, validation in (
            ("F", curves.best_F, curves.median_F, curves.validation_F),
            ("Y", curves.best_Y, curves.median_Y, curves.validation_Y)):
        for island in record.islands:
            _send(rr, f"{OBJECTIVES}/best_{quantity}/island_{island}", gens, best_values[island], recording)
            _send(rr, f"{OBJECTIVES}/median_{quantity}/island_{island}", gens, medians[island], recording)
        _send(rr, f"{OBJECTIVES}/best_{quantity}/all", gens, best_values[ALL_ISLANDS], recording)
        _send(rr, f"{OBJECTIVES}/best_{quantity}/validation", gens, validation, recording)
    rr.reset_time(recording=recording)
    return record


def run_blueprint(*, extra_views: Sequence[Any] = ()) -> rrb.Blueprint:
    """A layout: fronts (with the generation's offspring) | objectives | best program and facts.

    ``extra_views`` (e.g. a trajectory view over ``world/...``) go below the fronts.
    """
    _rerun()
    import rerun.blueprint as rrb

    left = rrb.Vertical(
        rrb.Spatial2DView(origin=f"/{FRONT}", name="Pareto fronts (F cm/s, Y deg/s; log; white: all islands)",
                          contents=[f"+ /{FRONT}/**", f"+ /{EVALUATED}/**"], background=(20, 20, 24)),
        *extra_views,
    )
    middle = rrb.Vertical(
        rrb.TimeSeriesView(origin=f"/{OBJECTIVES}/best_F", name="best F so far (cm/s)"),
        rrb.TimeSeriesView(origin=f"/{OBJECTIVES}/best_Y", name="best Y so far (deg/s)"),
        rrb.Horizontal(
            rrb.TimeSeriesView(origin=f"/{OBJECTIVES}/median_F", name="median F of the offspring (cm/s)"),
            rrb.TimeSeriesView(origin=f"/{OBJECTIVES}/median_Y", name="median Y of the offspring (deg/s)"),
        ),
        row_shares=[2, 2, 1],
    )
    right = rrb.Vertical(
        rrb.TextDocumentView(origin=f"/{BEST}", name="lowest Y so far"),
        rrb.Tabs(rrb.TextDocumentView(origin=f"/{SELECTED}", name="best.json"),
                 rrb.TextDocumentView(origin=f"/{RUN_SUMMARY}", name="run")),
    )
    return rrb.Blueprint(
        rrb.Horizontal(left, middle, right, column_shares=[3, 3, 2]),
        rrb.TimePanel(timeline=GENERATION),
        collapse_panels=False,
    )


def inspect_run(run_dir: str | Path, *, save: str | Path | None = None, spawn: bool = False,
                scale: str = "log", application_id: str = "imitgp") -> Path | None:
    """Show a run in Rerun: write an .rrd (``save``; default ``RUN_DIR/run.rrd``) or spawn a viewer.

    Returns the .rrd written, or None when a viewer was spawned (and nothing saved).

    Raises
    ------
    RecipeError
        Not a run directory, or its files are damaged (checked before anything is written).
    """
    rr = _rerun()
    record = load_run(run_dir)
    target = None if spawn and save is None else Path(save) if save is not None else record.path / "run.rrd"
    blueprint = run_blueprint()
    recording = rr.RecordingStream(application_id, recording_id=f"run-{record.path.resolve()}")
    recording.set_log_time_enabled(False)  # the generation timeline only
    recording.set_log_tick_enabled(False)
    if target is not None:
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            raise ImitgpError(f"{target}: cannot write there ({error.strerror})") from None
    # The sinks first, then the data (NOTES-apis.md).
    if spawn and target is not None:
        rr.spawn(connect=False)  # a viewer, fed by a gRPC sink beside the file
        recording.set_sinks(rr.FileSink(str(target)), rr.GrpcSink(), default_blueprint=blueprint)
    elif spawn:
        recording.spawn(default_blueprint=blueprint)
    else:
        recording.save(str(target), default_blueprint=blueprint)
    log_run(record, recording, scale=scale)
    recording.flush()
    recording.disconnect()
    return target
