"""A whole run in Rerun: Pareto fronts and objectives on a ``generation`` timeline (DESIGN.md "Viewing").

Read from the run directory (:func:`imitgp.evolve.rundir.load_run`); the fronts are
reconstructed from ``history.parquet`` as that module's docstring says. The fronts
are those of the last phase (its objectives: F and Y for imitation, G and C for goal
reaching); the objective curves are every phase's.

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
``run/objectives/best_<objective>/<series>``
    ``Scalars``: the lowest value of each objective (F, Y; G, C) evaluated so far, series
    ``island_<i>``, ``all``, and ``validation`` (the front's best on the validation set);
``run/objectives/median_<objective>/island_<i>``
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
from imitgp.evolve.rundir import ALL_ISLANDS, Front, RunRecord, load_run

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
    """View coordinates of (a, b) objective points: ``(log10 a, -log10 b)`` or ``(a, -b)``."""
    F, Y = np.asarray(F, np.float64), np.asarray(Y, np.float64)
    if scale == "log":
        return np.stack([np.log10(np.maximum(F, _FLOOR)), -np.log10(np.maximum(Y, _FLOOR))], axis=1)
    if scale == "linear":
        return np.stack([F, -Y], axis=1)
    raise ValueError(f"scale must be 'log' or 'linear', got {scale!r}")


def _labels(front: Front) -> list[str]:
    a, b = front.names
    return [f"{a} {x:.4g}, {b} {y:.4g}, size {s}, gen {g}, {h[:8]}"
            for x, y, s, g, h in zip(front.x, front.y, front.size, front.born, front.hashes)]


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
    F = np.concatenate([f.x for f in everything])
    Y = np.concatenate([f.y for f in everything])
    from imitgp.view._plots import label

    names = everything[0].names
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
        + [f"{label(names[0])}{', log' if scale == 'log' else ''}",
           f"{label(names[1])}{', log' if scale == 'log' else ''}"],
        radii=[tick * 0.01], colors=[(200, 200, 200)], show_labels=True), static=True, recording=recording)


def _log_front(rr: Any, entity: str, front: Front, scale: str, color: Sequence[int], radius: float,
               recording: Any, line: bool = False) -> None:
    positions = front_positions(front.x, front.y, scale) if len(front) else np.zeros((0, 2))
    rr.log(entity, rr.Points2D(positions, colors=[color], radii=[radius], labels=_labels(front),
                               show_labels=False), recording=recording)
    if line:
        rr.log(f"{entity}/line", rr.LineStrips2D([_staircase(positions)] if len(positions) else [],
                                                 colors=[color], radii=[radius * 0.25]), recording=recording)


def _number(value: float | None) -> str:
    return "—" if value is None or not math.isfinite(value) else f"{value:.4g}"


def _best_text(record: RunRecord, best: Any, generation: int) -> str:
    from imitgp.view._plots import label

    if best is None:
        return f"# Generation {generation}\n\nNo program evaluated successfully yet."
    where = "all islands" if best["island"] == ALL_ISLANDS else f"island {best['island']}"
    names = list(best["objectives"])
    lines = [f"# Generation {generation}: the best so far", "",
             "| | " + " | ".join(label(n) for n in names) + " |", "|---|" + "---:|" * len(names),
             "| training set | " + " | ".join(_number(best["objectives"][n]) for n in names) + " |"]
    if best["validation"] is not None:
        lines.append("| validation set | " + " | ".join(_number(best["validation"][n]) for n in names) + " |")
    lines += ["", f"hash `{best['hash']}`, {best['size']} nodes, evaluated at generation {best['born']} on {where}."]
    program = record.programs.get(best["hash"])
    if program is not None:
        chosen = record.best is not None and record.best.hash == best["hash"]
        lines += ["", "This is `best.json`." if chosen else "", "```text", program.pretty(), "```"]
    else:
        lines += ["", ("(Its tree is not kept: the run directory holds the programs of the last "
                      "generation only.)")]
    return "\n".join(lines)


def _summary_text(record: RunRecord) -> str:
    from imitgp.view.report import _facts

    lines = ["# Run", "", "| | |", "|---|---|"] + [f"| {k} | {v} |" for k, v in _facts(record)]
    a, b = (record.last_phase.objectives * 2)[:2] if len(record.last_phase.objectives) < 2 else \
        record.last_phase.objectives[:2]
    lines += ["", (f"Fronts: the non-dominated ({a}, {b}) of the individuals evaluated up to each generation of "
                  "the last phase, per island (programs count on the island that first evaluated them) and "
                  f"over all islands. Positions are (log10 {a}, -log10 {b}) in the log view: lower left is "
                  "better.")]
    return "\n".join(lines)


def _selected_text(record: RunRecord) -> str:
    best = record.best
    if best is None:
        return "# best.json\n\nNot written yet: the run has not finished."
    from imitgp.view._plots import label

    objectives = dict(best.objectives)
    names = list(record.last_phase.objectives)
    lines = ["# best.json (the selected controller)", "", "| | " + " | ".join(label(n) for n in names) + " |",
             "|---|" + "---:|" * len(names),
             "| training set | " + " | ".join(_number(objectives.get(n)) for n in names) + " |"]
    for which in ("validation", "test"):
        if objectives.get(which):
            lines.append(f"| {which} set | " + " | ".join(_number(objectives[which].get(n)) for n in names) + " |")
    lines += ["", (f"{best.size} nodes, depth {best.depth}, hash `{best.hash}`, generation "
                  f"{best.provenance.get('generation', '—')}"), "", "```text", best.pretty(), "```"]
    return "\n".join(lines)


UNITS = {"F": "cm/s", "Y": "deg/s", "G": "s", "C": "s"}


def _series_styles(rr: Any, record: RunRecord, recording: Any) -> None:
    names = [n for phase in record.phases for n in phase.objectives]
    for quantity, unit in ((n, UNITS.get(n, "")) for n in dict.fromkeys(names)):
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
    RunError
        Not a run directory, or its files are damaged.
    """
    if scale not in ("log", "linear"):
        raise ValueError(f"scale must be 'log' or 'linear', got {scale!r}")
    rr = _rerun()
    record = run_dir if isinstance(run_dir, RunRecord) else load_run(run_dir)
    h = record.history
    rr.log(RUN_SUMMARY, rr.TextDocument(_summary_text(record), media_type=rr.MediaType.MARKDOWN), static=True,
           recording=recording)
    rr.log(SELECTED, rr.TextDocument(_selected_text(record), media_type=rr.MediaType.MARKDOWN), static=True,
           recording=recording)
    _log_axes(rr, record, scale, recording)
    last = record.last_phase
    radius = 0.012 if scale == "log" else None
    if radius is None:
        spread = [f.x.max() for f in record.fronts() if len(f)]
        radius = 0.006 * (max(spread) if spread else 1.0)
    fronts = {island: {f.generation: f for f in record.fronts(island)} for island in [ALL_ISLANDS, *record.islands]}
    a, b = (last.objectives * 2)[:2] if len(last.objectives) < 2 else last.objectives[:2]
    train = (h["set"] != "validation") & (h["phase"] == last.index)
    best_by_generation = {entry["generation"]: entry for entry in record.best_by_generation() if entry}
    for g in record.phase_generations():
        rr.set_time(GENERATION, sequence=int(g), recording=recording)
        for island in record.islands:
            _log_front(rr, front_entity(island), fronts[island][g], scale, _island_color(island), radius, recording)
            at = train & (h["island"] == island) & (h["generation"] == g) & np.isfinite(h[a]) & np.isfinite(h[b])
            color = (*_island_color(island), 90)
            rr.log(f"{EVALUATED}/island_{island}", rr.Points2D(
                front_positions(h[a][at], h[b][at], scale), colors=[color], radii=[radius * 0.5]),
                recording=recording)
        _log_front(rr, front_entity(ALL_ISLANDS), fronts[ALL_ISLANDS][g], scale, ALL_COLOR, radius * 1.4,
                   recording, line=True)
        best = best_by_generation.get(int(g))
        if best is not None:
            values = best["objectives"]
            rr.log(f"{FRONT}/best", rr.Points2D(front_positions([values[a]], [values[b]], scale), colors=[BEST_COLOR],
                                                radii=[radius * 2.2], labels=[f"best: {a} {values[a]:.4g}, {b} "
                                                                              f"{values[b]:.4g}"],
                                                show_labels=False), recording=recording)
        rr.log(BEST, rr.TextDocument(_best_text(record, best, int(g)), media_type=rr.MediaType.MARKDOWN),
               recording=recording)
    _series_styles(rr, record, recording)
    for phase in record.phases:
        curves = record.curves(phase.index)
        gens = curves.generations
        for quantity in curves.names:
            for island in record.islands:
                _send(rr, f"{OBJECTIVES}/best_{quantity}/island_{island}", gens, curves.best[quantity][island],
                      recording)
                _send(rr, f"{OBJECTIVES}/median_{quantity}/island_{island}", gens,
                      curves.median[quantity][island], recording)
            _send(rr, f"{OBJECTIVES}/best_{quantity}/all", gens, curves.best[quantity][ALL_ISLANDS], recording)
            _send(rr, f"{OBJECTIVES}/best_{quantity}/validation", gens, curves.validation[quantity], recording)
    rr.reset_time(recording=recording)
    return record


def run_blueprint(*, extra_views: Sequence[Any] = (), objectives: Sequence[str] = ("F", "Y")) -> rrb.Blueprint:
    """A layout: fronts (with the generation's offspring) | objectives | best program and facts.

    ``extra_views`` (e.g. a trajectory view over ``world/...``) go below the fronts;
    ``objectives`` are the run's objective names (every phase's).
    """
    _rerun()
    import rerun.blueprint as rrb

    names = list(dict.fromkeys(objectives))
    front_names = ", ".join(f"{n} {UNITS.get(n, '')}".strip() for n in names[-2:])
    left = rrb.Vertical(
        rrb.Spatial2DView(origin=f"/{FRONT}", name=f"Pareto fronts ({front_names}; log; white: all islands)",
                          contents=[f"+ /{FRONT}/**", f"+ /{EVALUATED}/**"], background=(20, 20, 24)),
        *extra_views,
    )
    middle = rrb.Vertical(
        *[rrb.TimeSeriesView(origin=f"/{OBJECTIVES}/best_{n}", name=f"best {n} so far ({UNITS.get(n, '')})")
          for n in names],
        rrb.Horizontal(*[rrb.TimeSeriesView(origin=f"/{OBJECTIVES}/median_{n}",
                                            name=f"median {n} of the offspring ({UNITS.get(n, '')})")
                         for n in names]),
        row_shares=[2] * len(names) + [1],
    )
    right = rrb.Vertical(
        rrb.TextDocumentView(origin=f"/{BEST}", name="best so far"),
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
    RunError
        Not a run directory, or its files are damaged (checked before anything is written).
    """
    rr = _rerun()
    record = load_run(run_dir)
    target = None if spawn and save is None else Path(save) if save is not None else record.path / "run.rrd"
    blueprint = run_blueprint(objectives=[n for phase in record.phases for n in phase.objectives])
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
        rr.spawn(connect=False, recording=recording)  # a viewer, fed by a gRPC sink beside the file
        recording.set_sinks(rr.FileSink(str(target)), rr.GrpcSink(), default_blueprint=blueprint)
    elif spawn:
        recording.spawn(default_blueprint=blueprint)
    else:
        recording.save(str(target), default_blueprint=blueprint)
    log_run(record, recording, scale=scale)
    recording.flush()
    recording.disconnect()
    return target
