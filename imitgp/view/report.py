"""A run's report: PNG pictures and ``report.md`` (the run read by :mod:`imitgp.evolve.rundir`).

What ``imitgp report RUN_DIR`` writes (docs/report.md), without any viewer, for the
last phase (and, suffixed ``_phase<k>``, for each earlier one):

``fronts.png``
    the all-island Pareto front in the phase's objectives (F vs Y; G vs C, log-log)
    at a few generations, coloured by generation, as Fig. 6 of Barate & Manzanera
    (2009) shows it; the selected controller (``best.json``) as a star;
``fronts_by_island.png``
    the same, one panel per island;
``objectives.png``
    each objective's best per generation: each island, all islands, and the front's
    best on the validation set;
``commands.png``
    (imitation) recorded vs evolved forward (cm/s) and yaw (deg/s) on a few clips,
    test and validation clips first, for ``best.json``;
``trajectories.png``
    (goal reaching) ``best.json`` driven on the phase's courses, on the world map;
``report.md``
    the run's facts, the pictures, the selected program's tree, and its scores on
    every set beside the baselines' (constant predictor, ridge BC).

matplotlib (the ``viewer`` extra) is imported only when pictures are drawn.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from imitgp.errors import DatasetError, ImitgpError, RunError
from imitgp.evolve import rundir as _rundir

__all__ = [
    "ALL_ISLANDS",
    "VALIDATION",
    "ClipCommands",
    "Curves",
    "Front",
    "Report",
    "RunRecord",
    "commands_on_clips",
    "load_run",
    "write_report",
]

ALL_ISLANDS, VALIDATION = _rundir.ALL_ISLANDS, _rundir.VALIDATION
Front, Curves, RunRecord, load_run = _rundir.Front, _rundir.Curves, _rundir.RunRecord, _rundir.load_run


# -- commands on clips -----------------------------------------------------------------------


@dataclass(frozen=True)
class ClipCommands:
    """Recorded and evolved commands on one clip (cm/s, deg/s), with the clip's scores."""

    clip: str
    which: str  # "test", "validation", "train" or "clips"
    times_s: np.ndarray
    recorded_forward: np.ndarray
    recorded_yaw: np.ndarray
    forward: np.ndarray
    yaw: np.ndarray
    F: float
    Y: float
    error: str | None


def commands_on_clips(record: RunRecord, clips: int = 3) -> list[ClipCommands]:
    """Run ``best.json`` on up to ``clips`` of the run's clips: test, then validation, then train.

    Raises
    ------
    RunError
        The run has no ``best.json``.
    DatasetError
        The run's dataset is gone or lacks its clips.
    """
    if clips <= 0:
        return []
    if record.best is None:
        raise RunError(f"{record.path}: no best.json (the run has not finished); "
                          "use --clips 0 to leave the commands out")
    from imitgp.evaluate.imitation import Imitation
    from imitgp.evaluate.scoring import program_data

    try:
        data = program_data(record.path / "best.json", record.best)
    except DatasetError as error:
        raise DatasetError(f"{error}; use --clips 0 to leave the commands out") from None
    order = {"test": 0, VALIDATION: 1, "train": 2, "clips": 3}
    chosen = [(group.name, clip) for group in sorted(data.groups, key=lambda g: order.get(g.name, 9))
              for clip in group.clips][:clips]
    out = []
    for which, clip in chosen:
        fitness = Imitation([clip], rotation=data.rotation)
        result = fitness(record.best)
        (forward, yaw), = fitness.commands(record.best)
        F = result.parts[0]["F"] if result.parts else float("nan")
        Y = result.parts[0]["Y"] if result.parts else float("nan")
        out.append(ClipCommands(clip.name, which, np.asarray(clip.times_s, np.float64),
                                np.asarray(clip.forward_cmps, np.float64), np.asarray(clip.yaw_degps, np.float64),
                                np.asarray(forward, np.float64), np.asarray(yaw, np.float64), F, Y, result.error))
    return out


# -- the report ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Report:
    """What :func:`write_report` wrote: ``report.md`` and the pictures by name."""

    markdown: Path
    pictures: dict[str, Path]


def _number(value, digits: int = 4) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "—"
    return f"{value:.{digits}g}" if isinstance(value, float) else str(value)


def _duration(seconds: float | None) -> str:
    if seconds is None:
        return "—"
    if seconds < 120:
        return f"{seconds:.1f} s"
    if seconds < 7200:
        return f"{seconds / 60:.1f} min"
    return f"{seconds / 3600:.2f} h"


def _names(names: list[str]) -> str:
    return (", ".join(names[:12]) + (f" ... ({len(names) - 12} more)" if len(names) > 12 else "")) or "—"


def _learning(learning: dict) -> str:
    parts = [name for name in ("coefficients", "scaling") if learning.get(name)]
    if not parts:
        return "nothing (the paper's evaluation)"
    folds = learning.get("folds", 0)
    shrink = learning.get("shrinkage", "none") if learning.get("scaling") and folds >= 2 else "none"
    whom = "best.json's lines" if learning.get("shrinkage_on", "every") == "best" else "every program's lines"
    return " and ".join(parts) + (f" ({whom} shrunk toward the mean, {shrink} rule)" if shrink != "none" else "") + \
        (f"; training scores out of fold ({folds} folds)" if folds >= 2 else "")


def _default_select(record: RunRecord) -> str:
    from imitgp.evolve.rundir import _default_select as default

    return default(record.last_phase)


def _selected_on(record: RunRecord) -> str:
    """`` on the validation clips`` (or training) as best.json's provenance says; empty for older runs."""
    where = (record.best.provenance or {}).get("selected_on") if record.best is not None else None
    return f" on the {where} clips" if where in ("validation", "train") else ""


def _failed(record: RunRecord) -> int:
    h = record.history
    failed = np.zeros(len(h["generation"]), bool)
    for phase in record.phases:
        rows = (h["set"] != VALIDATION) & (h["phase"] == phase.index)
        failed |= rows & ~np.isfinite(h[phase.objectives[0]])
    return int(failed.sum())


def _phase_facts(record: RunRecord) -> list[tuple[str, str]]:
    """Per phase: what it evaluates on (clips of a dataset, courses of a world)."""
    info = record.info
    phases = info.get("phases") or []
    rows = []
    for k, phase in enumerate(phases):
        tag = f"phase {k + 1}: " if len(phases) > 1 else ""
        train = phase.get("train") or {}
        if phase.get("evaluation") == "goal":
            rows.append((f"{tag}goal reaching", f"world `{train.get('world')}`, courses {_names(train.get('courses') or [])}"
                         f"; t_max {train.get('t_max') or 'per course'} s; {phase.get('generations')} generations"))
            for which in ("validation", "test"):
                if phase.get(which):
                    rows.append((f"{tag}{which} courses", f"`{phase[which]['world']}`: "
                                 f"{_names(phase[which]['courses'])}"))
            continue
        rows.append((f"{tag}imitation", f"`{train.get('dataset', '—')}`; {phase.get('generations')} generations"))
        for which in ("train", "validation", "test"):
            names = (phase.get(which) or {}).get("clips") or []
            rows.append((f"{tag}{which} clips", f"{len(names)}: {_names(names)}"))
        fit = dict(train.get("fit") or {})
        shrunk_best = (phase.get("train_best") or {}).get("fit")  # shrinkage of best.json alone
        if shrunk_best:
            fit.update(shrinkage=shrunk_best.get("shrinkage", "none"), shrinkage_on="best")
        rows.append((f"{tag}fitted", _learning(fit)))
        rows.append((f"{tag}rotation", str(phase.get("rotation", "—"))))
    if not phases:  # a run of an earlier imitgp
        rows.append(("dataset", f"`{info.get('dataset') or '—'}`"))
    return rows


def _facts(record: RunRecord) -> list[tuple[str, str]]:
    info, recipe = record.info, record.recipe
    evolution = recipe.get("evolution", {})
    structure = recipe.get("structure", {})
    started = info.get("started")
    rows = [
        ("run", f"`{record.path.resolve()}`"),
        ("name", str(info.get("name") or recipe.get("name") or "—")),
        ("recipe", f"`{info['recipe']}`" if info.get("recipe") else "—"),
        ("status", str(info.get("status", "—"))),
        ("seed", str(info.get("seed", evolution.get("seed", "—")))),
        *_phase_facts(record),
        ("structure", (f"{structure.get('kind', '—')} (max depth {structure.get('max_depth', '—')}, "
                      f"max size {structure.get('max_size', '—')})")),
        ("islands x population", f"{len(record.islands)} x {evolution.get('population', '—')}"),
        ("objectives", ", ".join(record.last_phase.objectives) + (", size" if record.size_objective else "") +
         f"; best.json by lowest {recipe.get('objectives', {}).get('select') or _default_select(record)}"
         f"{_selected_on(record)}"),
        ("generations", str(int(record.generations[-1]) if len(record.generations) else 0)),
        ("evaluations", (f"{record.evaluations} (train)"
                        f" + {int((record.history['set'] == VALIDATION).sum())} (validation)")),
        ("failed evaluations", str(_failed(record))),
        ("evaluation time", _duration(float(np.nansum(record.history["seconds"])))),
        ("wall time", _duration(record.wall_seconds)),
    ]
    if isinstance(started, (int, float)):
        rows.append(("started", time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime(started))))
    if info.get("imitgp"):
        rows.append(("imitgp", str(info["imitgp"])))
    return rows


def _score_rows(record: RunRecord) -> list[str]:
    """best.json beside the baselines on every set of the last phase (Markdown table rows)."""
    from imitgp.view._plots import label

    objectives = dict(record.best.objectives) if record.best else {}
    phase = (record.info.get("phases") or [{}])[-1]
    info = record.last_phase
    columns = (*info.objectives, *info.details)
    imitation = info.evaluation == "imitation"
    baselines = (phase.get("baselines") or record.info.get("baselines") or {}) if imitation else {}
    fit = ((phase.get("train") or {}).get("fit") or record.info.get("learning") or {}) if imitation else {}
    folded = fit.get("folds", 0) >= 2 and (fit.get("coefficients") or fit.get("scaling"))
    lines = ["| set | controller | " + " | ".join(label(c) for c in columns) + " |",
             "|---|---|" + "---:|" * len(columns)]
    for which in ("train", VALIDATION, "test"):
        mine = objectives if which == "train" else objectives.get(which)
        if not mine:
            continue
        rows = [("evolved" + (" (out of fold)" if which == "train" and folded else ""), mine)]
        rows += [(name, scores) for name, scores in (baselines.get(which) or {}).items()]
        for who, scores in rows:
            lines.append(f"| {which} | {who} | " + " | ".join(_number(scores.get(c)) for c in columns) + " |")
    if imitation:
        lines += ["", ("F, Y: formula (3) per clip, mean over clips; RMSE per frame, pooled. Baselines fitted on the "
                       "training clips: `constant` (the training means) and `ridge` (ridge regression on downsampled "
                       f"pixels{_ridge_note(baselines)}). Rotation for flow de-rotation: "
                       f"{phase.get('rotation', record.info.get('rotation', '—'))}.")]
    else:
        lines += ["", ("G, C: formula (2), mean over the courses: G is the time to the goal (s), or t_max + d_min / "
                       "0.1 m/s when it was not reached; C the time within 18 cm of an obstacle (s); reached: "
                       "the number of courses whose goal was reached.")]
    return lines


def _ridge_note(baselines: dict) -> str:
    fitted = (baselines.get("fitted") or {}).get("ridge") or {}
    if not fitted:
        return ""
    return f", {fitted['pixels'][0]}x{fitted['pixels'][1]}, penalty {fitted['penalty']:g}"


def _markdown(record: RunRecord, pictures: dict[str, Path], out: Path, commands: list[ClipCommands],
              note: str | None) -> str:
    def link(name: str) -> str:
        path = pictures[name]
        try:
            return path.relative_to(out).as_posix()
        except ValueError:
            return str(path)

    name = record.info.get("name") or record.recipe.get("name") or record.path.name
    lines = [f"# Run report: {name}", "", "| | |", "|---|---|"]
    lines += [f"| {key} | {value} |" for key, value in _facts(record)]
    best = record.best
    lines += ["", "## Selected controller (best.json)", ""]
    if best is None:
        lines += ["No `best.json` yet: the run has not finished."]
    else:
        lines += _score_rows(record)
        lines += ["", (f"{best.structure} structure, {best.size} nodes, depth {best.depth}, hash `{best.hash}`, "
                      f"generation {best.provenance.get('generation', '—')}"
                      + (f", chosen from {best.provenance['selected_from']}" if best.provenance.get("selected_from")
                         else "") + "."), "",
                  "```text", best.pretty(), "```"]
    for phase in reversed(record.phases):
        suffix = "" if phase.index == record.last_phase.index else f"_phase{phase.index + 1}"
        title = f" (phase {phase.index + 1}: {phase.evaluation})" if len(record.phases) > 1 else ""
        a, b = (phase.objectives * 2)[:2] if len(phase.objectives) < 2 else phase.objectives[:2]
        lines += ["", f"## Pareto fronts{title}", "",
                  (f"Non-dominated {a} vs {b} on the training set, log-log, at a few generations (after "
                   "Fig. 6 of the paper); lower left is better. The star is the selected controller. Fronts "
                   "are rebuilt from `history.parquet`: at generation g, the non-dominated set of the "
                   "individuals evaluated up to g (an island counts only the programs first evaluated on it, "
                   "so migrants are missing from its panel)."),
                  "", f"![Pareto fronts by generation]({link('fronts' + suffix)})", "",
                  f"![Pareto fronts by island]({link('fronts_by_island' + suffix)})", "",
                  f"## Objectives over generations{title}", "",
                  (f"Lowest {', '.join(phase.objectives)} evaluated so far, per island and over all islands; the "
                   "validation curve is the best of the front's members on the validation set at each "
                   "generation (when it rises while the training curve falls, the programs over-learn)."), "",
                  f"![Objectives over generations]({link('objectives' + suffix)})", ""]
    if record.last_phase.evaluation == "goal":
        lines += ["## Trajectories", ""]
        if "trajectories" in pictures:
            lines += ["`best.json` driven on the last phase's courses (and test courses), on the world map "
                      "(after Figs. 9-12 of the paper).", "", f"![Trajectories]({link('trajectories')})", ""]
        else:
            lines += [note or "Left out (--clips 0).", ""]
    else:
        lines += ["## Commands: recorded vs evolved", ""]
        if commands:
            lines += [(f"`best.json` on {len(commands)} clip{'s' if len(commands) != 1 else ''} (test, then "
                      "validation clips first): recorded in black, evolved in red."), "",
                      "| clip | set | frames | F (cm/s) | Y (deg/s) |", "|---|---|---:|---:|---:|"]
            lines += [f"| {c.clip} | {c.which} | {len(c.times_s)} | {_number(c.F)} | {_number(c.Y)} |"
                      + (f" invalid: {c.error}" if c.error else "") for c in commands]
            lines += ["", f"![Recorded vs evolved commands]({link('commands')})", ""]
        else:
            lines += [note or "Left out (--clips 0).", ""]
    lines += ["## How to look further", "",
              "- `imitgp inspect RUN/best.json --rerun`: every node of the controller, frame by frame.",
              ("- `imitgp report RUN --rrd`: this run in the Rerun viewer (fronts and objectives on a "
              "`generation` timeline), written to `run.rrd` here; docs/report.md."), ""]
    return "\n".join(lines)


def _trajectories(record: RunRecord, path: Path) -> Path:
    """best.json on the last phase's training (and test) courses, on the map."""
    from imitgp.sim.goal import GoalSpec
    from imitgp.sim.render import render_tracks

    phase = (record.info.get("phases") or [{}])[-1]
    for which in ("test", "train"):
        described = phase.get(which)
        if not described:
            continue
        spec = GoalSpec(world=described["world"], courses=tuple(described["courses"]), t_max=described.get("t_max"),
                        size=tuple(described.get("size") or (320, 160)), hfov_deg=described.get("hfov_deg", 100.0))
        evaluator = spec.build()
        render_tracks(evaluator.sim.world, evaluator.runs(record.best), path.with_name(
            path.stem + ("_test" if which == "test" else "") + path.suffix),
            title=f"best.json on the {which} courses of {evaluator.sim.world.name}")
    return path


def write_report(run_dir: str | Path, out: str | Path | None = None, *, clips: int = 3) -> Report:
    """Write the pictures and ``report.md`` of a run into ``out`` (default ``RUN_DIR/report``).

    Parameters
    ----------
    run_dir : path-like
        A run directory (``imitgp evolve --out DIR``).
    out : path-like, optional
        Where to write; created if needed.
    clips : int
        How many clips to plot the commands of (test, then validation clips first); 0 leaves the
        commands picture out (for a run whose dataset is not at hand).

    Raises
    ------
    RunError
        Not a run directory, or damaged files.
    DatasetError
        The dataset the run used is gone (with ``clips > 0``).

    Notes
    -----
    A run still going (no ``best.json``) gets its fronts and curves, and a note instead
    of the commands.
    """
    from imitgp.view import _plots

    record = load_run(run_dir)
    target = Path(out) if out is not None else record.path / "report"
    try:
        target.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise ImitgpError(f"{target}: cannot create the report directory ({error.strerror})") from None
    note = None
    goal = record.last_phase.evaluation == "goal"
    commands: list[ClipCommands] = []
    if record.best is None:  # a run still going: its fronts and curves, no commands yet
        note = "No `best.json` yet (the run has not finished): nothing to plot."
    elif not goal:
        commands = commands_on_clips(record, clips)
    pictures = {}
    for phase in record.phases:
        suffix = "" if phase.index == record.last_phase.index else f"_phase{phase.index + 1}"
        pictures["fronts" + suffix] = _plots.fronts_figure(record, target / f"fronts{suffix}.png", phase.index)
        pictures["fronts_by_island" + suffix] = _plots.island_fronts_figure(
            record, target / f"fronts_by_island{suffix}.png", phase.index)
        pictures["objectives" + suffix] = _plots.objectives_figure(record, target / f"objectives{suffix}.png",
                                                                   phase.index)
    if commands:
        pictures["commands"] = _plots.commands_figure(commands, target / "commands.png")
    if goal and record.best is not None and clips > 0:
        pictures["trajectories"] = _trajectories(record, target / "trajectories.png")
    markdown = target / "report.md"
    markdown.write_text(_markdown(record, pictures, target, commands, note))
    return Report(markdown, pictures)
