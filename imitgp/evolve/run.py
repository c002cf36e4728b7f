"""Running an experiment: from a recipe to a run directory, with checkpoints and resume.

The run directory (DESIGN.md "Run directory"):

``recipe.toml``
    the recipe with every default filled in and paths made absolute;
``run.json``
    versions, seed, dataset fingerprint, clips of each set, rotation source, what
    is fitted, the baselines (constant predictor and ridge BC) on every set, the
    test scores of ``best.json``, status, timings;
``history.parquet``
    one row per evaluated individual (``set = train``) and per front member scored
    on the validation clips (``set = validation``): generation, island, phase,
    objectives, RMSE, size, depth, rank, program hash, evaluation seconds, error;
``checkpoint.json``
    the state after the last complete generation, written atomically (no pickle);
``front.json``
    the non-dominated programs of all islands with their objectives;
``best-by-generation.jsonl``
    the lowest-Y program after each generation (JSON lines), for the run views;
``best.json``
    the selected controller (by default the front's lowest Y), a program file
    that ``inspect``, ``eval`` and ``drive`` read, with its validation and test
    scores and the baselines' beside them.

With ``[learning]`` fitting, an evaluation returns the fitted program (fitted
coefficients, output scaling) and that is what the population keeps
(Lamarckian); the archive knows both the offspring's and the fitted program's
hash, and the history records the fitted one.

``--resume`` continues from the checkpoint and ends with the same front as an
uninterrupted run with the same seed (the engine's randomness depends only on the
seed, the generation and the island).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from imitgp import __version__
from imitgp.data.reader import Dataset
from imitgp.data.select import split_clips
from imitgp.errors import DatasetError, ImitgpError, ProgramError, RecipeError, RunInterrupted
from imitgp.evaluate.executor import ClipSet, load_clips, make_executor
from imitgp.evaluate.fitness import Evaluation
from imitgp.evaluate.fitting import FitOptions
from imitgp.evolve import engine
from imitgp.evolve.recipe import Recipe, load_recipe, to_toml
from imitgp.program.grammar import GRAMMAR_DIR, Grammar, load_grammar
from imitgp.program.operators import Limits, annotate_program
from imitgp.program.tree import STRUCTURES, Program

__all__ = ["GenerationReport", "RunInterrupted", "evolve", "load_front", "prepare"]

CHECKPOINT_FORMAT = "imitgp-checkpoint"
CHECKPOINT_VERSION = 1
DEFAULT_GRAMMARS = {
    "command": {"command": "command"},
    "free": {"command": "free"},
    "restricted": {"command": "restricted-command", "detection": "restricted-detection"},
}
HISTORY_COLUMNS = ["generation", "island", "phase", "set", "hash", "evaluated", "F", "Y", "rmse_forward",
                   "rmse_yaw", "size", "depth", "rank", "seconds", "error"]


@dataclass
class GenerationReport:
    """What the progress display shows after each generation."""

    generation: int
    generations: int
    phase: int
    best: list[tuple[float, float]]  # per island: best F, best Y
    evaluations: int
    evaluations_per_s: float
    seconds_left: float
    front_size: int
    validation: float | None
    migrated: bool
    baselines: dict | None = None  # the baselines' scores on the validation clips (else train)


@dataclass
class Plan:
    """A recipe resolved into what the run needs."""

    recipe: Recipe
    grammars: dict[str, Grammar]
    clips: ClipSet
    seeds: list[Program]
    config: engine.EvolutionConfig
    camera: dict
    rotation: str = "auto"  # the source the clips use (auto resolved; "mixed" when they differ)
    baselines: dict | None = None  # their scores per set (run.json "baselines")


def _grammars(recipe: Recipe) -> dict[str, Grammar]:
    kind = recipe.structure.kind
    names = dict(DEFAULT_GRAMMARS[kind])
    if recipe.structure.grammar:
        names["command"] = str(recipe.resolve(recipe.structure.grammar))
    if recipe.structure.detection_grammar:
        names["detection"] = str(recipe.resolve(recipe.structure.detection_grammar))
    grammars = {tree: load_grammar(name if Path(name).suffix else GRAMMAR_DIR / f"{name}.toml")
                for tree, name in names.items()}
    where = f"recipe {recipe.path.name}: [structure]"
    for tree, grammar in grammars.items():
        grammar.check_depth(recipe.structure.max_depth)
        root = STRUCTURES[kind][tree]
        if grammar.kind_of(grammar.start) is not root:
            raise RecipeError(f"{where} the {tree} tree gives {root.value}, but grammar {grammar.name} "
                              f"derives {grammar.kind_of(grammar.start).value}")
        if "previouslyFilteredImage" in grammar.uses() and not (kind == "restricted" and tree == "command"):
            raise RecipeError(f"{where} grammar {grammar.name} uses previouslyFilteredImage, which only the "
                              "command tree of the restricted structure can read")
    return grammars


def prepare(recipe: Recipe) -> Plan:
    """Resolve grammars, clips, seeds and the engine's configuration (checking everything)."""
    grammars = _grammars(recipe)
    path = recipe.resolve(recipe.dataset.path)
    where = f"recipe {recipe.path.name}: [dataset]"
    size = tuple(recipe.dataset.size) if recipe.dataset.size else None
    with Dataset.open(path) as ds:
        try:
            split = split_clips(ds, clips=recipe.dataset.clips, clip_seconds=recipe.dataset.clip_seconds,
                                test=recipe.dataset.test_clips, validation=recipe.dataset.validation_clips,
                                validation_fraction=recipe.dataset.validation)
        except DatasetError as error:
            raise RecipeError(f"{where} {error}") from None
        first = ds.clip(split.train[0], size=size)
    from imitgp.evaluate.context import rotation_source

    try:
        rotation = rotation_source(first, recipe.dataset.rotation)
    except ImitgpError as error:
        raise RecipeError(f"{where} rotation: {error}") from None
    seeds = []
    where = f"recipe {recipe.path.name}: [structure] seeds:"
    for seed_file in recipe.structure.seeds:
        try:
            seed = Program.load(recipe.resolve(seed_file))
            if seed.structure != recipe.structure.kind:
                raise RecipeError(f"{where} {seed_file} is a {seed.structure} program, the recipe evolves "
                                  f"{recipe.structure.kind}")
            seeds.append(annotate_program(seed, grammars))
        except ProgramError as error:
            raise RecipeError(f"{where} {error}") from None
        if seed.depth > recipe.structure.max_depth or max(t.size for t in seed.trees.values()) > \
                recipe.structure.max_size:
            raise RecipeError(f"{where} {seed_file} (depth {seed.depth}, size {seed.size}) exceeds "
                              "max_depth or max_size")
    ev = recipe.evolution
    config = engine.EvolutionConfig(
        structure=recipe.structure.kind, islands=ev.islands, population=ev.population, crossover=ev.crossover,
        mutation=ev.mutation, migration_interval=ev.migration_interval, migrants=min(ev.migrants, ev.population),
        seed=ev.seed, size_objective=recipe.objectives.size, param_mutation=ev.parameter_mutation,
        param_scale=ev.parameter_scale, init=ev.init,
        limits=Limits(recipe.structure.max_depth, recipe.structure.max_size))
    clips = ClipSet(str(path), split.train, split.validation, split.test, size, recipe.dataset.rotation,
                    FitOptions(coefficients=recipe.learning.coefficients, scaling=recipe.learning.scaling,
                               folds=recipe.learning.folds),
                    recipe.limits_dict)
    return Plan(recipe, grammars, clips, seeds, config, first.camera.to_dict(), rotation)


def _fingerprint(path: str) -> str:
    digest = hashlib.blake2b(digest_size=16)
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _write_json(path: Path, data) -> None:
    partial = path.with_name(path.name + ".part")
    partial.write_text(json.dumps(data, indent=1))
    os.replace(partial, path)


def _resolved_data(recipe: Recipe) -> dict:
    data = json.loads(json.dumps(recipe.data))
    data["dataset"]["path"] = str(recipe.resolve(recipe.dataset.path))
    for key in ("grammar", "detection_grammar"):
        if data["structure"][key]:
            data["structure"][key] = str(recipe.resolve(data["structure"][key]))
    data["structure"]["seeds"] = [str(recipe.resolve(s)) for s in data["structure"]["seeds"]]
    return data


def default_run_dir(recipe: Recipe) -> Path:
    """``runs/<name>``, or ``runs/<name>-2``... when taken."""
    base = Path(recipe.output.dir) if recipe.output.dir else Path("runs") / recipe.name
    candidate, k = base, 2
    while candidate.exists() and any(candidate.iterdir()):
        candidate, k = base.with_name(f"{base.name}-{k}"), k + 1
    return candidate


class _History:
    """History rows, written whole to ``history.parquet`` after each generation (atomically)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.rows: dict[str, list] = {c: [] for c in HISTORY_COLUMNS}

    def load(self, up_to_generation: int) -> None:
        import pyarrow.parquet as pq

        if not self.path.exists():
            return
        table = pq.read_table(self.path).to_pydict()
        keep = [i for i, g in enumerate(table["generation"]) if g <= up_to_generation]
        self.rows = {c: [table[c][i] for i in keep] for c in HISTORY_COLUMNS}

    def add(self, generation: int, island: int, phase: int, which: str, program: Program,
            evaluation: Evaluation, rank: int, evaluated: str | None = None) -> None:
        """A row; ``program`` is the one kept (fitted), ``evaluated`` the offspring's hash."""
        values = [generation, island, phase, which, program.hash, evaluated or program.hash, evaluation.F, evaluation.Y,
                  evaluation.rmse_forward, evaluation.rmse_yaw, program.size, program.depth, rank,
                  evaluation.seconds, evaluation.error]
        for column, value in zip(HISTORY_COLUMNS, values):
            self.rows[column].append(value)

    def write(self) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        schema = pa.schema([("generation", pa.int32()), ("island", pa.int16()), ("phase", pa.int16()),
                            ("set", pa.string()), ("hash", pa.string()), ("evaluated", pa.string()),
                            ("F", pa.float64()),
                            ("Y", pa.float64()), ("rmse_forward", pa.float64()), ("rmse_yaw", pa.float64()),
                            ("size", pa.int32()), ("depth", pa.int16()), ("rank", pa.int32()),
                            ("seconds", pa.float64()), ("error", pa.string())])
        partial = self.path.with_name(self.path.name + ".part")
        pq.write_table(pa.table(self.rows, schema=schema), partial)
        os.replace(partial, self.path)


class _BestLog:
    """``best-by-generation.jsonl``: the lowest-Y program of the populations after each
    generation (NSGA-II keeps that extreme point, so it is the lowest Y so far), for
    viewers that show the best program of every generation."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.lines: list[str] = []

    def load(self, up_to_generation: int) -> None:
        if self.path.is_file():
            self.lines = [line for line in self.path.read_text().splitlines()
                          if line and json.loads(line)["generation"] <= up_to_generation]

    def add(self, state: engine.EvolutionState) -> None:
        best = None
        for island in state.islands:
            for program, values in zip(island.programs, island.objectives):
                if np.isfinite(values).all() and (best is None or (values[1], values[0]) < (best[1][1], best[1][0])):
                    best = (program, values)
        if best is not None:
            self.lines.append(json.dumps({"generation": state.generation, "hash": best[0].hash,
                                          "F": float(best[1][0]), "Y": float(best[1][1]),
                                          "program": best[0].to_json()}))
        partial = self.path.with_name(self.path.name + ".part")
        partial.write_text("\n".join(self.lines) + ("\n" if self.lines else ""))
        os.replace(partial, self.path)


def _checkpoint(state: engine.EvolutionState, validation: dict, path: Path) -> None:
    _write_json(path, {
        "format": CHECKPOINT_FORMAT, "format_version": CHECKPOINT_VERSION,
        "generation": state.generation,
        "islands": [{"programs": [p.to_json() for p in island.programs],
                     "objectives": island.objectives.tolist()} for island in state.islands],
        "archive": state.archive, "validation": validation,
        "best_validation": state.best_validation, "stale": state.stale,
    })


def _restore(path: Path) -> tuple[engine.EvolutionState, dict]:
    if not path.is_file():
        raise RecipeError(f"{path.parent}: no checkpoint.json to resume from")
    try:
        data = json.loads(path.read_text())
        if data.get("format") != CHECKPOINT_FORMAT:
            raise ValueError("not a checkpoint")
        islands = [engine.Island([Program.from_json(p) for p in i["programs"]],
                                 np.asarray(i["objectives"], np.float64)) for i in data["islands"]]
        state = engine.EvolutionState(int(data["generation"]), islands, data["archive"],
                                      float(data["best_validation"]), int(data["stale"]))
        return state, data["validation"]
    except (ValueError, KeyError, TypeError, AttributeError, ImitgpError) as error:
        raise RecipeError(f"{path}: the checkpoint is damaged ({error})") from None


class _Fitted(OrderedDict):
    """Program hash -> the program the population keeps for it (fitted, limits set), for the
    recent ones: an offspring equal to one evaluated before takes its fitted form from here.
    One that fell out (or is unknown after a resume) is evaluated again, with the same result."""

    def __init__(self, capacity: int) -> None:
        super().__init__()
        self.capacity = capacity

    def keep(self, key: str, program: Program) -> None:
        self[key] = program
        self.move_to_end(key)
        while len(self) > self.capacity:
            self.popitem(last=False)


def _evaluate_new(programs: list[Program], executor, state: engine.EvolutionState,
                  config: engine.EvolutionConfig, fitted: _Fitted) -> dict[str, tuple[Program, Evaluation]]:
    """Evaluate the programs not in the archive yet (each distinct one once).

    Returns, for each newly archived hash, the program kept for it and its evaluation.
    """
    todo: dict[str, Program] = {}
    for p in programs:
        if not (p.hash in state.archive and p.hash in fitted) and p.hash not in todo:
            todo[p.hash] = p
    results = executor.evaluate(list(todo.values())) if todo else []
    out = {}
    for (key, program), result in zip(todo.items(), results):
        kept = Program.from_json(result.program) if result.program is not None else program
        fresh = key not in state.archive
        if fresh:
            state.archive[key] = engine.objective_vector(result.F, result.Y, kept.size, config)
            out[key] = (kept, result)
        state.archive.setdefault(kept.hash, state.archive[key])
        fitted.keep(key, kept)
        fitted.keep(kept.hash, kept)
    return out


def _kept(programs: list[Program], fitted: _Fitted) -> list[Program]:
    return [fitted.get(p.hash, p) for p in programs]


def _ranks(objectives: np.ndarray) -> np.ndarray:
    from imitgp.evolve import nsga2

    return nsga2.non_dominated_sort(objectives)


def _select(front: list[tuple[Program, np.ndarray]], criterion: str) -> tuple[Program, np.ndarray]:
    column = {"F": lambda v: v[0], "Y": lambda v: v[1], "sum": lambda v: v[0] + v[1]}[criterion]
    return min(front, key=lambda item: (column(item[1]), item[0].size, item[0].hash))


def evolve(recipe_path: str | os.PathLike, *, out: str | os.PathLike | None = None, seed: int | None = None,
           workers: int | None = None, resume: str | os.PathLike | None = None,
           progress: Callable[[GenerationReport], None] | None = None,
           overrides: dict[str, dict] | None = None) -> Path:
    """Run (or resume) an experiment; returns the run directory.

    Parameters
    ----------
    overrides : dict, optional
        Recipe values that win over the file, ``{"learning": {"folds": 0}}`` (``--set``);
        ``seed`` and ``workers`` win over both.

    Raises
    ------
    RecipeError, DatasetError, GrammarError
        For a bad recipe or its files (before anything runs).
    RunInterrupted
        On Ctrl-C, after the checkpoint of the last complete generation.
    """
    overrides = {section: dict(values) for section, values in (overrides or {}).items()}
    if seed is not None:
        overrides.setdefault("evolution", {})["seed"] = seed
    if workers is not None:
        overrides.setdefault("executor", {})["workers"] = workers
    recipe = load_recipe(recipe_path, overrides)
    plan = prepare(recipe)
    resolved = _resolved_data(recipe)
    if resume is not None:
        run_dir = Path(resume)
        stored = run_dir / "recipe.toml"
        if not stored.is_file():
            raise RecipeError(f"{run_dir}: not a run directory (no recipe.toml)")
        import tomllib

        try:
            before = tomllib.loads(stored.read_text())
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as error:
            raise RecipeError(f"{stored}: unreadable ({error})") from None
        current = json.loads(json.dumps(resolved))
        for data in (before, current):  # where evaluations run does not change the run
            data.pop("executor", None)
            data.get("output", {}).pop("dir", None)
        if before != current:
            raise RecipeError(f"{run_dir}: was run with another recipe or seed than {recipe.path.name}; "
                              "resume with the same ones (and the same --seed)")
        previous = run_dir / "run.json"
        if previous.is_file():
            fingerprint = json.loads(previous.read_text()).get("dataset_blake2")
            if fingerprint and fingerprint != _fingerprint(plan.clips.path):
                raise RecipeError(f"{run_dir}: the dataset {plan.clips.path} changed since the run started; "
                                  "its objectives would not compare")
        state, validation_scores = _restore(run_dir / "checkpoint.json")
    else:
        run_dir = Path(out) if out is not None else default_run_dir(recipe)
        if run_dir.exists() and any(run_dir.iterdir()):
            raise RecipeError(f"{run_dir}: exists and is not empty; choose another --out, or --resume it")
        run_dir.mkdir(parents=True, exist_ok=True)
        (run_dir / "recipe.toml").write_text(to_toml(_resolved_data(recipe)))
        state, validation_scores = None, {}
    history = _History(run_dir / "history.parquet")
    best_log = _BestLog(run_dir / "best-by-generation.jsonl")
    clips = plan.clips
    run_info = {
        "imitgp": __version__, "recipe": str(recipe.path), "name": recipe.name, "seed": plan.config.seed,
        "dataset": clips.path, "dataset_blake2": _fingerprint(clips.path),
        "train_clips": [c.name for c in clips.train], "validation_clips": [c.name for c in clips.validation],
        "test_clips": [c.name for c in clips.test], "rotation": plan.rotation,
        "learning": {"coefficients": clips.fit.coefficients, "scaling": clips.fit.scaling,
                     "folds": clips.fit.folds},
        "limits": {k: list(v) for k, v in (clips.limits or {}).items()},
        "populations": _population_count(plan),
        "camera": plan.camera, "status": "running", "started": time.time(),
    }
    if resume is not None and (run_dir / "run.json").is_file():
        run_info = {**json.loads((run_dir / "run.json").read_text()), "status": "running",
                    "resumed": time.time()}
        history.load(state.generation)
        best_log.load(state.generation)
    if "baselines" not in run_info:
        run_info["baselines"] = compute_baselines(plan)
    plan.baselines = run_info["baselines"]
    _write_json(run_dir / "run.json", run_info)
    try:
        executor = make_executor(recipe.executor.kind, plan.clips, workers=recipe.executor.workers,
                                 cache_bytes=recipe.executor.cache_mb << 20)
        try:
            state, validation_scores = _loop(plan, executor, state, validation_scores, history, best_log,
                                             run_dir, progress)
            best = _finish(plan, state, validation_scores, run_dir, executor, run_info["baselines"])
        finally:
            executor.close()
    except KeyboardInterrupt:
        run_info["status"] = "interrupted"
        _write_json(run_dir / "run.json", run_info)
        last = _last_generation(run_dir)
        if last == "none":
            raise RunInterrupted(f"interrupted before the initial population was evaluated; nothing to "
                                 f"resume in {run_dir} (start again)") from None
        again = f"imitgp evolve {recipe_path} --resume {run_dir}" + (f" --seed {seed}" if seed is not None else "")
        raise RunInterrupted(f"interrupted; the checkpoint holds generation {last}: continue with: {again}") from None
    except BaseException:
        run_info["status"] = "failed"
        _write_json(run_dir / "run.json", run_info)
        raise
    run_info.update(status="finished", finished=time.time(), generations=state.generation,
                    evaluations=len(state.archive),
                    best={key: best.get(key) for key in ("F", "Y", "size", "validation", "test")})
    _write_json(run_dir / "run.json", run_info)
    return run_dir


def _population_count(plan: Plan) -> dict:
    """How many populations the run evaluates (docs/evolution.md, "What a run evaluates")."""
    config = plan.config
    return {"islands": config.islands, "population": config.population,
            "generations": plan.recipe.total_generations,
            "at_most_evaluations": config.islands * config.population * (plan.recipe.total_generations + 1)}


def _last_generation(run_dir: Path) -> int | str:
    try:
        return json.loads((run_dir / "checkpoint.json").read_text())["generation"]
    except (OSError, ValueError, KeyError):
        return "none"


def _loop(plan: Plan, executor, state, validation_scores: dict, history: _History, best_log: _BestLog,
          run_dir: Path, progress) -> tuple[engine.EvolutionState, dict]:
    config, recipe = plan.config, plan.recipe
    total = recipe.total_generations
    started, evaluated = time.perf_counter(), 0
    first_generation = state.generation if state is not None else 0  # for the time-left estimate
    fitted = _Fitted(8 * config.islands * config.population)
    for island in state.islands if state is not None else []:
        for program in island.programs:
            fitted.keep(program.hash, program)
    if state is None:
        islands = engine.initial_population(config, plan.grammars, plan.seeds)
        state = engine.EvolutionState(0, [])
        results = _evaluate_new([p for island in islands for p in island], executor, state, config, fitted)
        evaluated += len(results)
        for i, programs in enumerate(islands):
            objectives = np.asarray([state.archive[p.hash] for p in programs], np.float64)
            state.islands.append(engine.Island(_kept(programs, fitted), objectives))
            ranks = _ranks(objectives)
            for program, rank in zip(programs, ranks):
                if program.hash in results:
                    kept, result = results.pop(program.hash)
                    history.add(0, i, 0, "train", kept, result, int(rank), program.hash)
        _validate(plan, executor, state, validation_scores, history, 0)
        _save(state, validation_scores, history, best_log, run_dir, plan)
        _report(progress, state, plan, evaluated, started, False, first_generation)
    patience = recipe.objectives.early_stopping
    while state.generation < total and not (patience and state.stale >= patience):
        offspring = engine.breed(state, config, plan.grammars)
        results = _evaluate_new([p for children in offspring for p in children], executor, state, config, fitted)
        evaluated += len(results)
        generation, phase = state.generation + 1, recipe.phase_of(state.generation + 1)
        for i, children in enumerate(offspring):
            combined = np.vstack([state.islands[i].objectives, [state.archive[c.hash] for c in children]])
            ranks = _ranks(combined)[len(state.islands[i].programs):]
            for child, rank in zip(children, ranks):
                if child.hash in results:
                    kept, result = results.pop(child.hash)
                    history.add(generation, i, phase, "train", kept, result, int(rank), child.hash)
        offspring = [_kept(children, fitted) for children in offspring]
        engine.survive(state, offspring, config)
        migrated = engine.migrate(state, config)
        _validate(plan, executor, state, validation_scores, history, phase)
        _save(state, validation_scores, history, best_log, run_dir, plan)
        _report(progress, state, plan, evaluated, started, migrated, first_generation)
    return state, validation_scores


def _validate(plan: Plan, executor, state, scores: dict, history: _History, phase: int) -> None:
    """Score the front on the validation clips; track the best for early stopping."""
    if not plan.clips.validation:
        return
    front = engine.front_of(state)
    todo = [p for p, _ in front if p.hash not in scores]
    for program, result in zip(todo, executor.evaluate(todo, "validation") if todo else []):
        scores[program.hash] = [result.F, result.Y, result.rmse_forward, result.rmse_yaw]
        history.add(state.generation, -1, phase, "validation", program, result, 0)
    column = {"F": 0, "Y": 1, "sum": None}[plan.recipe.objectives.select]
    values = [scores[p.hash] for p, _ in front]
    candidates = [v[0] + v[1] if column is None else v[column] for v in values]
    best = min((c for c in candidates if math.isfinite(c)), default=math.inf)  # NaN: failed on validation
    if best < state.best_validation - 1e-9:
        state.best_validation, state.stale = best, 0
    else:
        state.stale += 1


def _save(state, validation_scores, history: _History, best_log: _BestLog, run_dir: Path, plan: Plan) -> None:
    history.write()  # first: on resume, rows past the checkpoint are dropped from both
    best_log.add(state)
    _checkpoint(state, validation_scores, run_dir / "checkpoint.json")
    _write_front(plan, state, validation_scores, run_dir)


def _scores(values) -> dict:
    """F, Y and pooled RMSEs as JSON (null where the program failed)."""
    names = ("F", "Y", "rmse_forward", "rmse_yaw")
    return {name: _finite_or_none(value) for name, value in zip(names, values)}


def _clip_ranges(infos) -> list[dict]:
    return [{"name": c.name, "start_ns": c.start_ns, "end_ns": c.end_ns, "frames": c.frames} for c in infos]


def _program_record(plan: Plan, program: Program, values, validation: list | None, generation: int,
                    run_dir: Path, extra: dict | None = None) -> Program:
    objectives = {"F": float(values[0]), "Y": float(values[1]), "size": program.size}
    if validation is not None:  # null where the program failed on the validation clips
        objectives["validation"] = _scores(validation)
    objectives.update(extra or {})
    clips = plan.clips
    provenance = {"run": str(run_dir.resolve()), "recipe": str(plan.recipe.path), "generation": generation,
                  "seed": plan.config.seed, "dataset": clips.path, "rotation": plan.rotation,
                  "train_clips": [c.name for c in clips.train],
                  "validation_clips": [c.name for c in clips.validation],
                  "test_clips": [c.name for c in clips.test],
                  "clip_ranges": {which: _clip_ranges(getattr(clips, which))
                                  for which in ("train", "validation", "test")},
                  "hash": program.hash, "clip_size": list(clips.size) if clips.size else None,
                  "clip_seconds": plan.recipe.dataset.clip_seconds}
    return program.replace(grammar=program.grammar or plan.grammars["command"].name, camera=plan.camera,
                           objectives=objectives, provenance=provenance)


def _finite_or_none(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def _write_front(plan: Plan, state, validation_scores: dict, run_dir: Path) -> list:
    front = engine.front_of(state)
    records = [_program_record(plan, p, v, validation_scores.get(p.hash), state.generation, run_dir).to_json()
               for p, v in sorted(front, key=lambda item: tuple(item[1]))]
    _write_json(run_dir / "front.json", {"generation": state.generation, "programs": records})
    return front


def _finish(plan: Plan, state, validation_scores: dict, run_dir: Path, executor, baselines: dict | None) -> dict:
    """Select ``best.json``, score it once on the test clips, write it; returns its objectives."""
    front = engine.front_of(state)
    if not front:
        raise RecipeError(f"{run_dir}: every program failed to evaluate; see history.parquet's error column")
    best, values = _select(front, plan.recipe.objectives.select)
    extra: dict = {}
    if plan.clips.test:
        (result,) = executor.evaluate([best], "test")
        extra["test"] = _scores([result.F, result.Y, result.rmse_forward, result.rmse_yaw])
    if baselines:
        extra["baselines"] = {which: scores for which, scores in baselines.items() if which != "fitted"}
    record = _program_record(plan, best, values, validation_scores.get(best.hash), state.generation, run_dir, extra)
    record.save(run_dir / "best.json")
    return dict(record.objectives)


def compute_baselines(plan: Plan) -> dict | None:
    """The constant predictor and ridge BC fitted on the training clips, scored on every set."""
    if not plan.recipe.baselines.enabled:
        return None
    from imitgp.evaluate.baselines import fit_baselines

    clips = load_clips(plan.clips)
    fitted = fit_baselines(clips["train"], ridge_width=plan.recipe.baselines.ridge_width,
                           limits=plan.clips.limits)
    out: dict = {"fitted": fitted.describe()}
    for which, chosen in clips.items():
        if chosen:
            out[which] = {name: {k: _finite_or_none(v) for k, v in scores.items()}
                          for name, scores in fitted.scores(chosen).items()}
    return out


def _report(progress, state, plan: Plan, evaluated: int, started: float, migrated: bool,
            first_generation: int = 0) -> None:
    if progress is None:
        return
    elapsed = time.perf_counter() - started
    total = plan.recipe.total_generations
    done = max(state.generation - first_generation, 1)  # generations run in this session
    best = []
    for island in state.islands:
        finite = island.objectives[np.isfinite(island.objectives).all(axis=1)]
        best.append((float(finite[:, 0].min()), float(finite[:, 1].min())) if len(finite) else
                    (math.nan, math.nan))
    left = elapsed / done * (total - state.generation) if state.generation else math.nan
    progress(GenerationReport(state.generation, total, plan.recipe.phase_of(state.generation), best,
                              len(state.archive), evaluated / elapsed if elapsed > 0 else 0.0, left,
                              len(engine.front_of(state)),
                              state.best_validation if math.isfinite(state.best_validation) else None,
                              migrated, _targets(plan)))


def _targets(plan: Plan) -> dict | None:
    baselines = plan.baselines or {}
    for which in ("validation", "train"):
        if baselines.get(which):
            return {"set": which, **baselines[which]}
    return None


def load_front(run_dir: str | os.PathLike) -> list[Program]:
    """The programs of a run's ``front.json``."""
    path = Path(run_dir) / "front.json"
    if not path.is_file():
        raise RecipeError(f"{run_dir}: no front.json (not a run directory, or the run has not started)")
    return [Program.from_json(p, f"{path}: program {i}") for i, p in enumerate(json.loads(path.read_text())["programs"])]

