"""A run directory read back for viewing, and its report: PNG pictures and ``report.md``.

What ``imitgp report RUN_DIR`` writes (docs/report.md), without any viewer:

``fronts.png``
    the all-island Pareto front (F vs Y, log-log) at a few generations, coloured by
    generation, as Fig. 6 of Barate & Manzanera (2009) shows it; the selected
    controller (``best.json``) as a star;
``fronts_by_island.png``
    the same, one panel per island;
``objectives.png``
    best F and best Y per generation: each island, all islands, and the front's best
    on the validation clips;
``commands.png``
    recorded vs evolved forward (cm/s) and yaw (deg/s) on a few clips, test and
    validation clips first, for ``best.json``;
``report.md``
    the run's facts, the pictures, the selected program's tree, and its scores on
    every set beside the baselines' (constant predictor, ridge BC).

Fronts per generation (a reconstruction; the history holds the individuals
*evaluated* each generation, not the surviving populations): the front of island i
at generation g is the non-dominated set, in (F, Y), of every individual first
evaluated on island i at a generation <= g. NSGA-II is elitist, so a non-dominated
individual is only lost when the front outgrows the population; and the history
records a program on the island where it was first evaluated, so a migrant (or a
re-discovered program) counts on its first island only. The all-island front is
exact up to that crowding limit: it equals ``front.json`` at the last generation
(without a size objective). :func:`load_run` computes it incrementally
(front_g = non-dominated(front_{g-1} + rows of g)), so it is linear in the history.

matplotlib (the ``viewer`` extra) is imported only when pictures are drawn.
"""

from __future__ import annotations

import json
import math
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from imitgp.errors import DatasetError, ImitgpError, ProgramError, RecipeError
from imitgp.evolve.nsga2 import non_dominated_sort
from imitgp.program.tree import Program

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

ALL_ISLANDS = -1  # the island number of the all-island front
VALIDATION = "validation"
_NUMERIC = ("generation", "island", "phase", "F", "Y", "rmse_forward", "rmse_yaw", "size", "depth", "rank",
            "seconds")
_TEXT = ("set", "hash", "error")


@dataclass(frozen=True)
class Front:
    """The non-dominated individuals (in F, Y) of one island (or all) at one generation.

    Sorted by F. ``F`` cm/s, ``Y`` deg/s (formula 3); ``generation`` is the generation
    each individual was evaluated at.
    """

    generation: int
    island: int  # ALL_ISLANDS for the all-island front
    F: np.ndarray
    Y: np.ndarray
    size: np.ndarray
    hashes: tuple[str, ...]
    born: np.ndarray  # int: the generation each member was evaluated

    def __len__(self) -> int:
        return len(self.F)


@dataclass(frozen=True)
class Curves:
    """Objectives over generations ``generations`` (float arrays, NaN where none).

    ``best_F[i]``, ``best_Y[i]``: the lowest F (cm/s) and Y (deg/s) evaluated on island
    i up to each generation (elitism keeps it in the population), ``i`` from
    :attr:`RunRecord.islands`, with :data:`ALL_ISLANDS` for all of them;
    ``median_F[i]``, ``median_Y[i]``: the median over the individuals evaluated on island
    i *at* that generation (the offspring), finite ones only;
    ``validation_F``, ``validation_Y``: the lowest F and Y on the validation clips among
    the members of the all-island front at that generation (the front the engine scores
    on validation clips; it can rise again: over-learning).
    """

    generations: np.ndarray
    best_F: dict[int, np.ndarray]
    best_Y: dict[int, np.ndarray]
    median_F: dict[int, np.ndarray]
    median_Y: dict[int, np.ndarray]
    validation_F: np.ndarray
    validation_Y: np.ndarray


@dataclass(frozen=True)
class Best:
    """The lowest-Y individual evaluated up to a generation (all islands)."""

    generation: int
    hash: str
    F: float
    Y: float
    size: int
    island: int
    born: int
    validation: tuple[float, float] | None


@dataclass
class RunRecord:
    """A run directory, read: facts, the history as columns, fronts and curves.

    ``history`` maps each column of ``history.parquet`` to a numpy array (strings as
    object arrays). ``programs`` maps hash to the programs still known (checkpoint,
    front and best JSON: only the last generation's).
    """

    path: Path
    info: dict
    recipe: dict
    history: dict[str, np.ndarray]
    best: Program | None
    programs: dict[str, Program] = field(default_factory=dict)
    size_objective: bool = False
    _fronts: dict[int, list[Front]] | None = field(default=None, repr=False)
    _engine_fronts: list[set[str]] | None = field(default=None, repr=False)

    # -- facts ----------------------------------------------------------------------------

    @property
    def generations(self) -> np.ndarray:
        """0 .. the last generation in the history."""
        return np.arange(int(self.history["generation"].max()) + 1 if len(self.history["generation"]) else 0)

    @property
    def islands(self) -> list[int]:
        train = self.history["set"] != VALIDATION
        return sorted(int(i) for i in np.unique(self.history["island"][train]))

    @property
    def evaluations(self) -> int:
        return int((self.history["set"] != VALIDATION).sum())

    @property
    def train_clips(self) -> list[str]:
        return list(self.info.get("train_clips") or (self.best.provenance.get("train_clips") if self.best else []))

    @property
    def validation_clips(self) -> list[str]:
        return list(self.info.get("validation_clips") or
                    (self.best.provenance.get("validation_clips") if self.best else []) or [])

    @property
    def wall_seconds(self) -> float | None:
        start, end = self.info.get("started"), self.info.get("finished")
        if isinstance(start, (int, float)) and isinstance(end, (int, float)):
            return float(end - start)
        return None

    # -- reconstruction -------------------------------------------------------------------

    def _train(self, island: int | None = None) -> np.ndarray:
        mask = self.history["set"] != VALIDATION
        if island is not None and island != ALL_ISLANDS:
            mask &= self.history["island"] == island
        return mask

    def fronts(self, island: int = ALL_ISLANDS) -> list[Front]:
        """The (F, Y) front of ``island`` (or all) at every generation, see the module's notes."""
        if self._fronts is None:
            self._fronts = {i: self._reconstruct(i) for i in [ALL_ISLANDS, *self.islands]}
        if island not in self._fronts:
            raise ValueError(f"no island {island} in {self.path} (islands: {self.islands})")
        return self._fronts[island]

    def _reconstruct(self, island: int) -> list[Front]:
        h = self.history
        rows = np.flatnonzero(self._train(island) & np.isfinite(h["F"]) & np.isfinite(h["Y"]))
        by_generation = {int(g): rows[h["generation"][rows] == g] for g in np.unique(h["generation"][rows])}
        kept = np.zeros(0, np.int64)
        out = []
        for g in self.generations:
            kept = _non_dominated(np.concatenate([kept, by_generation.get(int(g), kept[:0])]), h["F"], h["Y"])
            kept = kept[np.lexsort((h["Y"][kept], h["F"][kept]))]
            out.append(Front(int(g), island, h["F"][kept].astype(np.float64), h["Y"][kept].astype(np.float64),
                             h["size"][kept].astype(np.int64), tuple(str(x) for x in h["hash"][kept]),
                             h["generation"][kept].astype(np.int64)))
        return out

    def engine_fronts(self) -> list[set[str]]:
        """Hashes of the all-island front on the engine's objectives (F, Y, and size if it
        is one) per generation: the programs the engine scores on the validation clips."""
        if self._engine_fronts is None:
            h = self.history
            columns = [h["F"], h["Y"]] + ([h["size"].astype(np.float64)] if self.size_objective else [])
            values = np.stack(columns, axis=1)
            rows = np.flatnonzero(self._train() & np.isfinite(values).all(axis=1))
            kept = np.zeros(0, np.int64)
            out = []
            for g in self.generations:
                kept = np.concatenate([kept, rows[h["generation"][rows] == g]])
                if len(kept):
                    kept = kept[non_dominated_sort(values[kept]) == 0]
                out.append({str(x) for x in h["hash"][kept]})
            self._engine_fronts = out
        return self._engine_fronts

    def curves(self) -> Curves:
        h = self.history
        gens = self.generations
        best_F, best_Y, median_F, median_Y = {}, {}, {}, {}
        for island in [ALL_ISLANDS, *self.islands]:
            mask = self._train(island)
            lo_F, lo_Y = np.full(len(gens), np.nan), np.full(len(gens), np.nan)
            mid_F, mid_Y = np.full(len(gens), np.nan), np.full(len(gens), np.nan)
            for g in gens:
                at = mask & (h["generation"] == g)
                F, Y = h["F"][at], h["Y"][at]
                F, Y = F[np.isfinite(F)], Y[np.isfinite(Y)]
                lo_F[g] = F.min() if len(F) else np.nan
                lo_Y[g] = Y.min() if len(Y) else np.nan
                mid_F[g] = np.median(F) if len(F) else np.nan
                mid_Y[g] = np.median(Y) if len(Y) else np.nan
            best_F[island], best_Y[island] = _running_min(lo_F), _running_min(lo_Y)
            median_F[island], median_Y[island] = mid_F, mid_Y
        validation_F, validation_Y = np.full(len(gens), np.nan), np.full(len(gens), np.nan)
        scores = self.validation_scores()
        if scores:
            for g, members in zip(gens, self.engine_fronts()):
                known = [scores[x] for x in members if x in scores and scores[x][0] <= g]
                F = [s[1] for s in known if math.isfinite(s[1])]
                Y = [s[2] for s in known if math.isfinite(s[2])]
                validation_F[g] = min(F) if F else np.nan
                validation_Y[g] = min(Y) if Y else np.nan
        return Curves(gens, best_F, best_Y, median_F, median_Y, validation_F, validation_Y)

    def validation_scores(self) -> dict[str, tuple[int, float, float]]:
        """hash -> (generation scored, F, Y) on the validation clips."""
        h = self.history
        out: dict[str, tuple[int, float, float]] = {}
        for k in np.flatnonzero(h["set"] == VALIDATION):
            out.setdefault(str(h["hash"][k]), (int(h["generation"][k]), float(h["F"][k]), float(h["Y"][k])))
        return out

    def best_by_generation(self) -> list[Best | None]:
        """The lowest-Y individual (ties: lower F, then smaller) evaluated up to each generation."""
        h = self.history
        rows = np.flatnonzero(self._train() & np.isfinite(h["Y"]))
        scores = self.validation_scores()
        out: list[Best | None] = []
        current: int | None = None
        for g in self.generations:
            at = rows[h["generation"][rows] == g]
            candidates = ([current] if current is not None else []) + list(at)
            if candidates:
                current = min(candidates, key=lambda k: (h["Y"][k], h["F"][k], h["size"][k]))
            if current is None:
                out.append(None)
                continue
            key = str(h["hash"][current])
            validated = scores.get(key)
            out.append(Best(int(g), key, float(h["F"][current]), float(h["Y"][current]), int(h["size"][current]),
                            int(h["island"][current]), int(h["generation"][current]),
                            (validated[1], validated[2]) if validated and validated[0] <= g else None))
        return out


def _running_min(values: np.ndarray) -> np.ndarray:
    filled = np.where(np.isnan(values), np.inf, values)
    out = np.minimum.accumulate(filled) if len(filled) else filled
    return np.where(np.isinf(out), np.nan, out)


def _non_dominated(rows: np.ndarray, F: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """The rows not dominated in (F, Y), one per distinct (F, Y) pair."""
    if len(rows) == 0:
        return rows
    values = np.stack([F[rows], Y[rows]], axis=1).astype(np.float64)
    _, first = np.unique(values, axis=0, return_index=True)
    rows, values = rows[np.sort(first)], values[np.sort(first)]
    return rows[non_dominated_sort(values) == 0]


# -- reading a run directory ---------------------------------------------------------------


def _read_json(path: Path) -> dict:
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise RecipeError(f"{path}: unreadable ({error})") from None
    if not isinstance(data, dict):
        raise RecipeError(f"{path}: a JSON object is expected")
    return data


def _read_history(path: Path) -> dict[str, np.ndarray]:
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(path).to_pydict()
    except Exception as error:  # noqa: BLE001 - pyarrow raises many kinds
        raise RecipeError(f"{path}: not a readable history ({type(error).__name__}: {error})") from None
    missing = [c for c in (*_NUMERIC, *_TEXT) if c not in table]
    if missing:
        raise RecipeError(f"{path}: not a run history (no column {missing[0]!r})")
    out: dict[str, np.ndarray] = {}
    for column in _NUMERIC:
        values = [math.nan if v is None else v for v in table[column]]
        dtype = np.float64 if column in ("F", "Y", "rmse_forward", "rmse_yaw", "seconds") else np.int64
        out[column] = np.asarray(values, dtype=np.float64).astype(dtype) if values else np.zeros(0, dtype)
    for column in _TEXT:
        out[column] = np.asarray(table[column], dtype=object)
    if not len(out["generation"]) or not (out["set"] != VALIDATION).any():
        raise RecipeError(f"{path}: no evaluated individual yet (the run has not finished a generation)")
    return out


def _known_programs(run_dir: Path, best: Program | None) -> dict[str, Program]:
    """Programs by hash: each generation's lowest-Y one, the last checkpoint, front, best."""
    found: dict[str, Program] = {}
    checkpoint, front = run_dir / "checkpoint.json", run_dir / "front.json"
    blobs = []
    if checkpoint.is_file():
        blobs += [p for island in _read_json(checkpoint).get("islands", []) for p in island.get("programs", [])]
    if front.is_file():
        blobs += list(_read_json(front).get("programs", []))
    per_generation = run_dir / "best-by-generation.jsonl"
    if per_generation.is_file():  # the lowest-Y program of every generation
        for line in per_generation.read_text().splitlines():
            try:
                blobs.append(json.loads(line)["program"])
            except (ValueError, KeyError, TypeError):
                continue
    for blob in blobs:
        try:
            program = Program.from_json(blob)
        except ProgramError:
            continue
        found.setdefault(program.hash, program)
    if best is not None:
        found[best.hash] = best
    return found


def load_run(run_dir: str | Path) -> RunRecord:
    """Read a run directory (``imitgp evolve --out DIR``).

    Raises
    ------
    RecipeError
        Not a run directory, or its history or JSON files are unreadable.
    ProgramError
        ``best.json`` is there but malformed.
    """
    path = Path(run_dir)
    if not path.is_dir():
        raise RecipeError(f"{path}: no such run directory")
    history_path = path / "history.parquet"
    if not history_path.is_file():
        raise RecipeError(f"{path}: not a run directory (no history.parquet); give the --out "
                          "directory of imitgp evolve")
    info = _read_json(path / "run.json") if (path / "run.json").is_file() else {}
    recipe: dict = {}
    if (path / "recipe.toml").is_file():
        try:
            recipe = tomllib.loads((path / "recipe.toml").read_text())
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
            raise RecipeError(f"{path / 'recipe.toml'}: unreadable ({error})") from None
    best = Program.load(path / "best.json") if (path / "best.json").is_file() else None
    history = _read_history(history_path)
    size_objective = bool(recipe.get("objectives", {}).get("size", False))
    return RunRecord(path, info, recipe, history, best, _known_programs(path, best), size_objective)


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
    RecipeError
        The run has no ``best.json``.
    DatasetError
        The run's dataset is gone or lacks its clips.
    """
    if clips <= 0:
        return []
    if record.best is None:
        raise RecipeError(f"{record.path}: no best.json (the run has not finished); "
                          "use --clips 0 to leave the commands out")
    from imitgp.evaluate.fitness import ImitationFitness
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
        fitness = ImitationFitness([clip], rotation=data.rotation)
        result = fitness(record.best)
        (forward, yaw), = fitness.commands(record.best)
        F = result.clips[0].F if result.clips else float("nan")
        Y = result.clips[0].Y if result.clips else float("nan")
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
    return " and ".join(parts) + (f"; training scores out of fold ({folds} folds)" if folds >= 2 else "")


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
        ("dataset", f"`{info.get('dataset') or '—'}`"),
        ("train clips", f"{len(record.train_clips)}: {_names(record.train_clips)}"),
        ("validation clips", f"{len(record.validation_clips)}: {_names(record.validation_clips)}"),
        ("test clips", f"{len(info.get('test_clips') or [])}: {_names(info.get('test_clips') or [])}"),
        ("fitted", _learning(info.get("learning") or {})),
        ("structure", (f"{structure.get('kind', '—')} (max depth {structure.get('max_depth', '—')}, "
                      f"max size {structure.get('max_size', '—')})")),
        ("islands x population", f"{len(record.islands)} x {evolution.get('population', '—')}"),
        ("objectives", "F, Y" + (", size" if record.size_objective else "") +
         f"; selected by lowest {recipe.get('objectives', {}).get('select', 'Y')}"),
        ("generations", str(int(record.generations[-1]) if len(record.generations) else 0)),
        ("evaluations", (f"{record.evaluations} (train)"
                        f" + {int((record.history['set'] == VALIDATION).sum())} (validation)")),
        ("failed evaluations", str(int((~np.isfinite(record.history["Y"][record._train()])).sum()))),
        ("evaluation time", _duration(float(np.nansum(record.history["seconds"])))),
        ("wall time", _duration(record.wall_seconds)),
    ]
    if isinstance(started, (int, float)):
        rows.append(("started", time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime(started))))
    if info.get("imitgp"):
        rows.append(("imitgp", str(info["imitgp"])))
    return rows


def _score_rows(record: RunRecord) -> list[str]:
    """best.json beside the baselines on every set (Markdown table rows)."""
    objectives = dict(record.best.objectives) if record.best else {}
    baselines = record.info.get("baselines") or {}
    learning = record.info.get("learning") or {}
    folded = learning.get("folds", 0) >= 2 and (learning.get("coefficients") or learning.get("scaling"))
    lines = ["| set | controller | F (cm/s) | Y (deg/s) | RMSE forward | RMSE yaw |", "|---|---|---:|---:|---:|---:|"]
    for which in ("train", VALIDATION, "test"):
        mine = objectives if which == "train" else objectives.get(which)
        if not mine:
            continue
        rows = [("evolved" + (" (out of fold)" if which == "train" and folded else ""), mine)]
        rows += [(name, scores) for name, scores in (baselines.get(which) or {}).items()]
        for who, scores in rows:
            lines.append(f"| {which} | {who} | {_number(scores.get('F'))} | {_number(scores.get('Y'))} | "
                         f"{_number(scores.get('rmse_forward'))} | {_number(scores.get('rmse_yaw'))} |")
    lines += ["", ("F, Y: formula (3) per clip, mean over clips; RMSE per frame, pooled. Baselines fitted on the "
                   "training clips: `constant` (the training means) and `ridge` (ridge regression on downsampled "
                   f"pixels{_ridge_note(baselines)}). Rotation for flow de-rotation: "
                   f"{record.info.get('rotation', '—')}.")]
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
                      f"generation {best.provenance.get('generation', '—')}."), "",
                  "```text", best.pretty(), "```"]
    lines += ["", "## Pareto fronts", "",
              ("Non-dominated F (forward error, cm/s) vs Y (yaw error, deg/s) on the training clips, "
              "log-log, at a few generations (after Fig. 6 of the paper); lower left is better. "
              "The star is the selected controller. Fronts are rebuilt from `history.parquet`: at "
              "generation g, the non-dominated set of the individuals evaluated up to g (an island "
              "counts only the programs first evaluated on it, so migrants are missing from its panel)."),
              "", f"![Pareto fronts by generation]({link('fronts')})", "",
              f"![Pareto fronts by island]({link('fronts_by_island')})", "",
              "## Objectives over generations", "",
              ("Lowest F and Y evaluated so far, per island and over all islands; the validation curve is "
              "the best of the front's members on the validation clips at each generation (when it rises "
              "while the training curve falls, the programs over-learn)."), "",
              f"![Objectives over generations]({link('objectives')})", ""]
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
    RecipeError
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
    if record.best is None:  # a run still going: its fronts and curves, no commands yet
        commands, note = [], "No `best.json` yet (the run has not finished): no commands to plot."
    else:
        commands = commands_on_clips(record, clips)
    pictures = {
        "fronts": _plots.fronts_figure(record, target / "fronts.png"),
        "fronts_by_island": _plots.island_fronts_figure(record, target / "fronts_by_island.png"),
        "objectives": _plots.objectives_figure(record, target / "objectives.png"),
    }
    if commands:
        pictures["commands"] = _plots.commands_figure(commands, target / "commands.png")
    markdown = target / "report.md"
    markdown.write_text(_markdown(record, pictures, target, commands, note))
    return Report(markdown, pictures)
