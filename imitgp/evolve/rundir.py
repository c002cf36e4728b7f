"""The run directory: every file an evolution writes, written and read back in this module.

DESIGN.md "Run directory"; ``imitgp evolve`` writes it through this module and
``imitgp inspect RUN_DIR``, ``imitgp report`` and ``--resume`` read it through it:

``recipe.toml``
    the recipe with every default filled in and paths made absolute;
``run.json``
    versions, seed, dataset fingerprint, the phases (evaluation, objective names,
    generations, what each evaluates on), the sets of clips or courses, rotation
    source, what is fitted, the baselines, best.json's scores, status, timings;
``history.parquet``
    one row per evaluated individual (``set = train``), per front member scored on
    the validation set (``set = validation``) and per individual re-evaluated when a
    phase begins: generation, island, phase, set, hash (of the program kept),
    evaluated (of the offspring evaluated), one column per objective and detail of
    every phase (NaN in the others' rows), size, depth, rank, seconds, error;
``checkpoint.json``
    the state after the last complete generation (no pickle);
``front.json``
    the non-dominated programs of all islands with their objectives;
``best-by-generation.jsonl``
    each generation's best program by the selection objective (JSON lines);
``best.json``
    the selected controller, a program file ``inspect``, ``eval`` and ``drive`` read.

Every file is written to a temporary name and renamed (:mod:`imitgp._files`).

:func:`load_run` reads a run back as a :class:`RunRecord`: its facts, the history
as columns, and per phase the Pareto fronts and objective curves by generation.
Fronts per generation are a reconstruction (the history holds the individuals
*evaluated* each generation, not the surviving populations): the front of island i
at generation g is the non-dominated set of every individual first evaluated on
island i in that phase at a generation <= g. NSGA-II is elitist, so a non-dominated
individual is only lost when the front outgrows the population; a migrant counts
on its first island only. The all-island front is exact up to that crowding limit.
"""

from __future__ import annotations

import hashlib
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from imitgp._files import atomic_write_text, atomic_write_with
from imitgp.errors import ProgramError, RunError
from imitgp.evolve.nsga2 import non_dominated_sort
from imitgp.program.tree import Program

__all__ = [
    "ALL_ISLANDS",
    "BASE_COLUMNS",
    "CHECKPOINT_FORMAT",
    "TAIL_COLUMNS",
    "VALIDATION",
    "BestLog",
    "Curves",
    "Front",
    "History",
    "PhaseInfo",
    "RunRecord",
    "history_file",
    "load_run",
    "read_json",
    "write_json",
]

CHECKPOINT_FORMAT = "imitgp-checkpoint"
CHECKPOINT_VERSION = 2
ALL_ISLANDS = -1  # the island number of the all-island front
VALIDATION = "validation"
BASE_COLUMNS = ["generation", "island", "phase", "set", "hash", "evaluated"]
TAIL_COLUMNS = ["size", "depth", "rank", "seconds", "error"]
_INTEGER = {"generation": "int32", "island": "int16", "phase": "int16", "size": "int32", "depth": "int16",
            "rank": "int32"}
_TEXT = {"set", "hash", "evaluated", "error"}


# -- writing -------------------------------------------------------------------------------


def write_json(path: Path, data: Any) -> None:
    """JSON, written atomically."""
    atomic_write_text(path, json.dumps(data, indent=1))


def read_json(path: Path) -> dict:
    """A JSON object; RunError naming the file when it is unreadable."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise RunError(f"{path}: unreadable ({error})") from None
    if not isinstance(data, dict):
        raise RunError(f"{path}: a JSON object is expected")
    return data


class History:
    """History rows, written whole to ``history.parquet`` after each generation.

    ``measures`` are the objective and detail columns of every phase, in order.
    """

    def __init__(self, path: Path, measures: list[str]) -> None:
        self.path = path
        self.columns = BASE_COLUMNS + list(measures) + TAIL_COLUMNS
        self.measures = list(measures)
        self.rows: dict[str, list] = {c: [] for c in self.columns}

    def load(self, up_to_generation: int, phase: int | None = None) -> None:
        """The rows already written, up to a generation (on resume) and, within it, up to
        ``phase`` (a phase change keeps the generation number: rows of a later phase there
        were written after the checkpoint)."""
        import pyarrow.parquet as pq

        if not self.path.exists():
            return
        try:
            table = pq.read_table(self.path).to_pydict()
        except Exception as error:  # noqa: BLE001 - pyarrow raises many kinds
            raise RunError(f"{self.path}: not a readable history ({type(error).__name__}: {error})") from None
        missing = [c for c in self.columns if c not in table]
        if missing:
            raise RunError(f"{self.path}: not this run's history (no column {missing[0]!r})")
        keep = [i for i, (g, f) in enumerate(zip(table["generation"], table["phase"]))
                if g < up_to_generation or (g == up_to_generation and (phase is None or f <= phase))]
        self.rows = {c: [table[c][i] for i in keep] for c in self.columns}

    def add(self, generation: int, island: int, phase: int, which: str, program: Program, score: Any,
            rank: int, evaluated: str | None = None) -> None:
        """A row; ``program`` is the one kept (fitted), ``evaluated`` the offspring's hash."""
        values = {**{m: math.nan for m in self.measures}, **score.objectives, **score.details}
        row = [generation, island, phase, which, program.hash, evaluated or program.hash,
               *[float(values.get(m, math.nan)) for m in self.measures],
               program.size, program.depth, rank, score.seconds, score.error]
        for column, value in zip(self.columns, row):
            self.rows[column].append(value)

    def write(self) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        fields = []
        for column in self.columns:
            kind = pa.string() if column in _TEXT else getattr(pa, _INTEGER[column])() if column in _INTEGER \
                else pa.float64()
            fields.append((column, kind))
        table = pa.table(self.rows, schema=pa.schema(fields))
        atomic_write_with(self.path, lambda partial: pq.write_table(table, partial))


class BestLog:
    """``best-by-generation.jsonl``: the best program of the populations after each generation
    by the selection objective (NSGA-II keeps that extreme point), for the run views."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.lines: list[str] = []

    def load(self, up_to_generation: int, phase: int | None = None) -> None:
        if self.path.is_file():
            self.lines = [line for line in self.path.read_text().splitlines()
                          if line and _not_after(json.loads(line), up_to_generation, phase)]

    def add(self, generation: int, phase: int, names: tuple[str, ...], key, islands) -> None:
        """The island member with the lowest ``key(objectives)`` (ties: lower others)."""
        best = None
        for island in islands:
            for program, values in zip(island.programs, island.objectives):
                if np.isfinite(values).all() and (best is None or (key(values), tuple(values)) <
                                                  (key(best[1]), tuple(best[1]))):
                    best = (program, values)
        if best is not None:
            self.lines.append(json.dumps({"generation": generation, "phase": phase, "hash": best[0].hash,
                                          "objectives": dict(zip(names, map(float, best[1]))),
                                          "program": best[0].to_json()}))
        atomic_write_text(self.path, "\n".join(self.lines) + ("\n" if self.lines else ""))


def _digest(data: dict) -> str:
    """A fingerprint of the engine's state: a resume refuses a checkpoint edited or damaged since."""
    text = json.dumps(data, sort_keys=True, separators=(",", ":"))
    return hashlib.blake2b(text.encode(), digest_size=16).hexdigest()


def write_checkpoint(path: Path, data: dict) -> None:
    """``checkpoint.json`` (``data``: the engine's state as JSON, see :func:`read_checkpoint`),
    with the digest of its content."""
    write_json(path, {"format": CHECKPOINT_FORMAT, "format_version": CHECKPOINT_VERSION,
                      "digest": _digest(data), **data})


def read_checkpoint(path: Path) -> dict:
    """The checkpoint's data (RunError when absent, foreign, damaged or edited)."""
    if not path.is_file():
        raise RunError(f"{path.parent}: no checkpoint.json to resume from")
    data = read_json(path)
    if data.get("format") != CHECKPOINT_FORMAT:
        raise RunError(f"{path}: not an imitgp checkpoint")
    if data.get("format_version") != CHECKPOINT_VERSION:
        raise RunError(f"{path}: checkpoint format {data.get('format_version')!r} is not this imitgp's "
                          f"({CHECKPOINT_VERSION}); start the run again")
    state = {k: v for k, v in data.items() if k not in ("format", "format_version", "digest")}
    if "digest" in data and data["digest"] != _digest(state):
        raise RunError(f"{path}: the checkpoint was changed or damaged since it was written (its digest "
                       "does not match); resume from a copy made by imitgp, or start the run again")
    return state


def write_front(path: Path, generation: int, phase: int, records: list[dict]) -> None:
    write_json(path, {"generation": generation, "phase": phase, "programs": records})


def _not_after(line: dict, generation: int, phase: int | None) -> bool:
    """Whether a best-log line comes no later than ``generation`` (and ``phase`` within it)."""
    if line["generation"] != generation:
        return line["generation"] < generation
    return phase is None or line.get("phase", 0) <= phase


def load_front(run_dir: str | Path) -> list[Program]:
    """The programs of a run's ``front.json``."""
    path = Path(run_dir) / "front.json"
    if not path.is_file():
        raise RunError(f"{run_dir}: no front.json (not a run directory, or the run has not started)")
    return [Program.from_json(p, f"{path}: program {i}") for i, p in enumerate(read_json(path)["programs"])]


# -- reading: the run for views ----------------------------------------------------------------


@dataclass(frozen=True)
class PhaseInfo:
    """One phase of a run as ``run.json`` records it."""

    index: int
    evaluation: str
    objectives: tuple[str, ...]
    details: tuple[str, ...] = ()
    first: int = 0  # generation whose population the phase scores first
    last: int = 0
    describe: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Front:
    """The non-dominated individuals (in the phase's first two objectives) of one island (or
    all) at one generation, sorted by the first. ``born`` is when each was evaluated."""

    generation: int
    island: int  # ALL_ISLANDS for the all-island front
    names: tuple[str, str]
    x: np.ndarray
    y: np.ndarray
    size: np.ndarray
    hashes: tuple[str, ...]
    born: np.ndarray

    def __len__(self) -> int:
        return len(self.x)


@dataclass(frozen=True)
class Curves:
    """Objectives over the generations of a phase (float arrays, NaN where none).

    ``best[name][i]``: the lowest value of objective ``name`` evaluated on island i up to
    each generation (:data:`ALL_ISLANDS` for all); ``median[name][i]``: the median over the
    individuals evaluated at that generation; ``validation[name]``: the lowest on the
    validation set among the members of the all-island front then (it can rise again:
    over-learning).
    """

    generations: np.ndarray
    names: tuple[str, ...]
    best: dict[str, dict[int, np.ndarray]]
    median: dict[str, dict[int, np.ndarray]]
    validation: dict[str, np.ndarray]


@dataclass
class RunRecord:
    """A run directory, read: facts, the history as columns, and per phase fronts and curves.

    ``history`` maps each column of ``history.parquet`` to a numpy array (strings as
    object arrays). ``programs`` maps hash to the programs still known (checkpoint,
    front, best and each generation's best).
    """

    path: Path
    info: dict
    recipe: dict
    history: dict[str, np.ndarray]
    best: Program | None
    programs: dict[str, Program] = field(default_factory=dict)
    size_objective: bool = False
    phases: list[PhaseInfo] = field(default_factory=list)
    _cache: dict = field(default_factory=dict, repr=False)

    # -- facts ----------------------------------------------------------------------------

    @property
    def generations(self) -> np.ndarray:
        """0 .. the last generation in the history."""
        g = self.history["generation"]
        return np.arange(int(g.max()) + 1 if len(g) else 0)

    @property
    def last_phase(self) -> PhaseInfo:
        return self.phases[-1]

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

    def phase(self, index: int | None = None) -> PhaseInfo:
        return self.phases[-1 if index is None else index]

    def phase_generations(self, index: int | None = None) -> np.ndarray:
        """The generations at which a phase's individuals were evaluated."""
        info = self.phase(index)
        return np.arange(info.first, info.last + 1)

    # -- reconstruction -------------------------------------------------------------------

    def _rows(self, phase: int, island: int | None = None, which: str = "train") -> np.ndarray:
        h = self.history
        mask = (h["set"] != VALIDATION) if which == "train" else (h["set"] == VALIDATION)
        mask &= h["phase"] == phase
        if island is not None and island != ALL_ISLANDS:
            mask &= h["island"] == island
        return mask

    def fronts(self, island: int = ALL_ISLANDS, phase: int | None = None) -> list[Front]:
        """The front of ``island`` (or all) at every generation of ``phase`` (default: the last),
        in its first two objectives."""
        info = self.phase(phase)
        key = ("fronts", info.index, island)
        if key not in self._cache:
            if island != ALL_ISLANDS and island not in self.islands:
                raise ValueError(f"no island {island} in {self.path} (islands: {self.islands})")
            self._cache[key] = self._reconstruct(island, info)
        return self._cache[key]

    def _reconstruct(self, island: int, info: PhaseInfo) -> list[Front]:
        h = self.history
        a, b = (info.objectives + info.objectives)[:2] if len(info.objectives) == 1 else info.objectives[:2]
        rows = np.flatnonzero(self._rows(info.index, island) & np.isfinite(h[a]) & np.isfinite(h[b]))
        by_generation = {int(g): rows[h["generation"][rows] == g] for g in np.unique(h["generation"][rows])}
        kept = np.zeros(0, np.int64)
        out = []
        for g in range(info.first, info.last + 1):
            kept = _non_dominated(np.concatenate([kept, by_generation.get(g, kept[:0])]), h[a], h[b])
            kept = kept[np.lexsort((h[b][kept], h[a][kept]))]
            out.append(Front(g, island, (a, b), h[a][kept].astype(np.float64), h[b][kept].astype(np.float64),
                             h["size"][kept].astype(np.int64), tuple(str(x) for x in h["hash"][kept]),
                             h["generation"][kept].astype(np.int64)))
        return out

    def engine_fronts(self, phase: int | None = None) -> list[set[str]]:
        """Hashes of the all-island front on the engine's objectives (and size if it is one)
        per generation of a phase: the programs the engine scores on the validation set."""
        info = self.phase(phase)
        key = ("engine", info.index)
        if key not in self._cache:
            h = self.history
            columns = [h[name] for name in info.objectives]
            columns += [h["size"].astype(np.float64)] if self.size_objective else []
            values = np.stack(columns, axis=1)
            rows = np.flatnonzero(self._rows(info.index) & np.isfinite(values).all(axis=1))
            kept = np.zeros(0, np.int64)
            out = []
            for g in range(info.first, info.last + 1):
                kept = np.concatenate([kept, rows[h["generation"][rows] == g]])
                if len(kept):
                    kept = kept[non_dominated_sort(values[kept]) == 0]
                out.append({str(x) for x in h["hash"][kept]})
            self._cache[key] = out
        return self._cache[key]

    def curves(self, phase: int | None = None) -> Curves:
        info = self.phase(phase)
        h = self.history
        gens = self.phase_generations(info.index)
        best: dict[str, dict[int, np.ndarray]] = {n: {} for n in info.objectives}
        median: dict[str, dict[int, np.ndarray]] = {n: {} for n in info.objectives}
        for island in [ALL_ISLANDS, *self.islands]:
            mask = self._rows(info.index, island)
            for name in info.objectives:
                low, mid = np.full(len(gens), np.nan), np.full(len(gens), np.nan)
                for k, g in enumerate(gens):
                    values = h[name][mask & (h["generation"] == g)]
                    values = values[np.isfinite(values)]
                    if len(values):
                        low[k], mid[k] = values.min(), np.median(values)
                best[name][island], median[name][island] = _running_min(low), mid
        validation = {n: np.full(len(gens), np.nan) for n in info.objectives}
        scores = self.validation_scores(info.index)
        if scores:
            for k, members in enumerate(self.engine_fronts(info.index)):
                g = gens[k]
                known = [scores[x] for x in members if x in scores and scores[x][0] <= g]
                for name in info.objectives:
                    values = [s[1][name] for s in known if math.isfinite(s[1][name])]
                    validation[name][k] = min(values) if values else np.nan
        return Curves(gens, info.objectives, best, median, validation)

    def validation_scores(self, phase: int | None = None) -> dict[str, tuple[int, dict[str, float]]]:
        """hash -> (generation scored, objectives) on the validation set of a phase."""
        info = self.phase(phase)
        h = self.history
        out: dict[str, tuple[int, dict[str, float]]] = {}
        for k in np.flatnonzero(self._rows(info.index, which=VALIDATION)):
            out.setdefault(str(h["hash"][k]), (int(h["generation"][k]),
                                                {n: float(h[n][k]) for n in info.objectives}))
        return out

    def best_by_generation(self, phase: int | None = None) -> list[dict | None]:
        """The individual lowest in the phase's selection objective evaluated up to each of its
        generations: ``{"generation", "hash", "objectives", "size", "island", "born", "validation"}``."""
        info = self.phase(phase)
        h = self.history
        order = _selection(self, info)
        rows = np.flatnonzero(self._rows(info.index) & np.isfinite(order))
        scores = self.validation_scores(info.index)
        out: list[dict | None] = []
        current: int | None = None
        for g in self.phase_generations(info.index):
            at = rows[h["generation"][rows] == g]
            candidates = ([current] if current is not None else []) + list(at)
            if candidates:
                current = min(candidates, key=lambda k: (order[k], h["size"][k]))
            if current is None:
                out.append(None)
                continue
            key = str(h["hash"][current])
            validated = scores.get(key)
            out.append({"generation": int(g), "hash": key,
                        "objectives": {n: float(h[n][current]) for n in info.objectives},
                        "size": int(h["size"][current]), "island": int(h["island"][current]),
                        "born": int(h["generation"][current]),
                        "validation": validated[1] if validated and validated[0] <= g else None})
        return out


def _selection(record: RunRecord, info: PhaseInfo) -> np.ndarray:
    """The selection criterion of a phase for every history row (the recipe's select)."""
    h = record.history
    select = (record.recipe.get("objectives", {}).get("select") or "") if info.index == len(record.phases) - 1 else ""
    if select == "sum":
        return np.sum([h[n] for n in info.objectives], axis=0)
    name = select if select in info.objectives else _default_select(info)
    return h[name]


def _default_select(info: PhaseInfo) -> str:
    from imitgp.evaluate.evaluation import spec_class

    try:
        return spec_class(info.evaluation).select or info.objectives[-1]
    except RunError:
        return info.objectives[-1]


def _running_min(values: np.ndarray) -> np.ndarray:
    filled = np.where(np.isnan(values), np.inf, values)
    out = np.minimum.accumulate(filled) if len(filled) else filled
    return np.where(np.isinf(out), np.nan, out)


def _non_dominated(rows: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The rows not dominated in (a, b), one per distinct (a, b) pair."""
    if len(rows) == 0:
        return rows
    values = np.stack([a[rows], b[rows]], axis=1).astype(np.float64)
    _, first = np.unique(values, axis=0, return_index=True)
    rows, values = rows[np.sort(first)], values[np.sort(first)]
    return rows[non_dominated_sort(values) == 0]


def read_history(path: Path) -> dict[str, np.ndarray]:
    """``history.parquet`` as numpy columns (integers, floats with NaN, strings as objects)."""
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(path).to_pydict()
    except Exception as error:  # noqa: BLE001 - pyarrow raises many kinds
        raise RunError(f"{path}: not a readable history ({type(error).__name__}: {error})") from None
    missing = [c for c in (*BASE_COLUMNS[:5], *TAIL_COLUMNS) if c not in table]
    if missing:
        raise RunError(f"{path}: not a run history (no column {missing[0]!r})")
    out: dict[str, np.ndarray] = {}
    for column, values in table.items():
        if column in _TEXT:
            out[column] = np.asarray(values, dtype=object)
            continue
        numbers = [math.nan if v is None else v for v in values]
        dtype = np.int64 if column in _INTEGER else np.float64
        out[column] = np.asarray(numbers, dtype=np.float64).astype(dtype) if numbers else np.zeros(0, dtype)
    if not len(out["generation"]) or not (out["set"] != VALIDATION).any():
        raise RunError(f"{path}: no evaluated individual yet (the run has not finished a generation)")
    return out


def _known_programs(run_dir: Path, best: Program | None) -> dict[str, Program]:
    """Programs by hash: each generation's best, the last checkpoint, front, best."""
    found: dict[str, Program] = {}
    checkpoint, front = run_dir / "checkpoint.json", run_dir / "front.json"
    blobs = []
    if checkpoint.is_file():
        blobs += [p for island in read_json(checkpoint).get("islands", []) for p in island.get("programs", [])]
    if front.is_file():
        blobs += list(read_json(front).get("programs", []))
    per_generation = run_dir / "best-by-generation.jsonl"
    if per_generation.is_file():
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


def _phase_infos(info: dict, history: dict[str, np.ndarray]) -> list[PhaseInfo]:
    recorded = info.get("phases") or [{"evaluation": "imitation", "objectives": ["F", "Y"]}]
    out = []
    for index, phase in enumerate(recorded):
        rows = history["phase"] == index
        generations = history["generation"][rows]
        first, last = (int(generations.min()), int(generations.max())) if len(generations) else (0, -1)
        out.append(PhaseInfo(index, str(phase.get("evaluation", "imitation")), tuple(phase.get("objectives", ("F", "Y"))),
                             tuple(phase.get("details", ())), first, last, dict(phase.get("train") or {})))
    return [p for p in out if p.last >= p.first] or out[:1]


def history_file(run_dir: str | Path) -> Path:
    """``RUN_DIR/history.parquet``; RunError saying what is missing otherwise."""
    path = Path(run_dir)
    if not path.is_dir():
        raise RunError(f"{path}: no such run directory")
    history_path = path / "history.parquet"
    if not history_path.is_file():
        raise RunError(f"{path}: not a run directory (no history.parquet); give the --out "
                       "directory of imitgp evolve")
    return history_path


def load_run(run_dir: str | Path) -> RunRecord:
    """Read a run directory (``imitgp evolve --out DIR``).

    Raises
    ------
    RunError
        Not a run directory, or its history or JSON files are unreadable.
    ProgramError
        ``best.json`` is there but malformed.
    """
    path = Path(run_dir)
    history_path = history_file(path)
    info = read_json(path / "run.json") if (path / "run.json").is_file() else {}
    recipe: dict = {}
    if (path / "recipe.toml").is_file():
        try:
            recipe = tomllib.loads((path / "recipe.toml").read_text())
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
            raise RunError(f"{path / 'recipe.toml'}: unreadable ({error})") from None
    best = Program.load(path / "best.json") if (path / "best.json").is_file() else None
    history = read_history(history_path)
    size_objective = bool(recipe.get("objectives", {}).get("size", False))
    return RunRecord(path, info, recipe, history, best, _known_programs(path, best), size_objective,
                     _phase_infos(info, history))
