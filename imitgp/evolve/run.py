"""Running an experiment: from a recipe to a run directory, phase by phase, with resume.

A run is a list of phases (``[[phases]]``), each with its evaluation (imitation of a
dataset, goal reaching in a world; :mod:`imitgp.evaluate.evaluation`), its data and
its generations. The engine (:mod:`imitgp.evolve.engine`) breeds; this module has
the new programs evaluated by an executor under the phase's training evaluation,
scores the front on its validation set every generation, and at a phase change
re-evaluates the whole population under the new objectives (the history records
the phase). At the end ``best.json`` is chosen from the last phase's front and
scored once on its test set; chosen on a validation set (``select_on``), the candidates
are that front and the phase's best front member on validation so far, which may have
left the front since (Gagne's choice against over-learning, sec. 5.3). The run
directory is written through :mod:`imitgp.evolve.rundir`.

With ``[learning]`` fitting, an imitation evaluation returns the fitted program
(fitted coefficients, output scaling) and that is what the population keeps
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
import tomllib
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from imitgp import __version__
from imitgp.errors import ImitgpError, ProgramError, RecipeError, RunError, RunInterrupted
from imitgp.evaluate.evaluation import EvaluationSpec, Score, spec_class
from imitgp.evaluate.executor import make_executor
from imitgp.evolve import engine, rundir
from imitgp.evolve.recipe import SCHEMA, Recipe, load_recipe, to_toml
from imitgp.program.grammar import Grammar, load_grammar
from imitgp.program.operators import Limits, annotate_program
from imitgp.program.structures import get_structure
from imitgp.program.tree import Program
from imitgp.registry import get, known

__all__ = ["GenerationReport", "PhasePlan", "Plan", "RunInterrupted", "evolve", "load_front", "prepare"]

load_front = rundir.load_front


@dataclass
class GenerationReport:
    """What the progress display shows after each generation."""

    generation: int
    generations: int
    phase: int
    names: tuple[str, ...]  # the phase's objectives
    best: list[tuple[float, ...]]  # per island: the lowest of each objective
    evaluations: int
    evaluations_per_s: float
    seconds_left: float
    front_size: int
    validation: float | None
    migrated: bool
    baselines: dict | None = None  # the baselines' scores on the validation clips (else train)
    cache: dict | None = None  # the training evaluation's subtree cache: hits, misses, bytes (all workers)
    faults: int = 0  # workers that died, evaluations past the time limit, so far


@dataclass
class PhasePlan:
    """One phase resolved: its evaluation on every set, objectives, baselines."""

    index: int
    evaluation: str
    generations: int
    specs: dict[str, EvaluationSpec]  # "train", and "validation"/"test" when there are
    objectives: tuple[str, ...]
    details: tuple[str, ...]
    camera: dict
    rotation: str | None = None  # imitation: the rotation source (auto resolved)
    baselines: dict | None = None  # imitation: the baselines' scores per set
    seeds: list[Program] = field(default_factory=list)  # put into the population when the phase starts

    def key(self, which: str) -> str:
        return f"{self.index}/{which}"

    def describe(self) -> dict:
        out = {"index": self.index, "evaluation": self.evaluation, "generations": self.generations,
               "objectives": list(self.objectives), "details": list(self.details)}
        if self.seeds:  # what was put in when the phase started
            out["seeds"] = [seed.hash for seed in self.seeds]
        for which, spec in self.specs.items():
            out[which] = spec.describe()
        if self.rotation:
            out["rotation"] = self.rotation
        return out


@dataclass
class Plan:
    """A recipe resolved into what the run needs."""

    recipe: Recipe
    grammars: dict[str, Grammar]
    phases: list[PhasePlan]
    seeds: list[Program]
    config: engine.EvolutionConfig
    extra: dict = field(default_factory=dict)

    @property
    def last(self) -> PhasePlan:
        return self.phases[-1]

    @property
    def specs(self) -> dict[str, EvaluationSpec]:
        return {phase.key(which): spec for phase in self.phases for which, spec in phase.specs.items()}

    def phase_at(self, generation: int) -> PhasePlan:
        return self.phases[self.recipe.phase_of(generation)]


def _grammars(recipe: Recipe) -> dict[str, Grammar]:
    shape = get_structure(recipe.structure.kind)
    names = dict(shape.grammars)
    if recipe.structure.grammar:
        names["command"] = recipe.resolve_file(recipe.structure.grammar)
    if recipe.structure.detection_grammar:
        names["detection"] = recipe.resolve_file(recipe.structure.detection_grammar)
    grammars = {tree: load_grammar(name) for tree, name in names.items()}
    where = f"recipe {recipe.path.name}: [structure]"
    for tree, grammar in grammars.items():
        grammar.check_depth(recipe.structure.max_depth)
        root = shape.trees[tree]
        if grammar.kind_of(grammar.start) is not root:
            raise RecipeError(f"{where} the {tree} tree gives {root.value}, but grammar {grammar.name} "
                              f"derives {grammar.kind_of(grammar.start).value}")
        reading = sorted(name for name in grammar.uses() if known(name) and get(name).reads_filtered)
        if reading and not shape.may_read_filtered(tree):
            raise RecipeError(f"{where} grammar {grammar.name} uses {reading[0]}, which only the "
                              "command tree of the restricted structure can read")
    return grammars


def _phase_plan(recipe: Recipe, index: int) -> PhasePlan:
    phase = recipe.phases[index]
    cls = spec_class(phase.evaluation)
    where = f"recipe {recipe.path.name}: [{cls.table}]" if len(recipe.phases) == 1 else \
        f"recipe {recipe.path.name}: [[phases]] {index + 1}:"
    specs = cls.plan(phase.table, recipe, where)
    train = specs["train"]
    rotation = None
    if phase.evaluation == "imitation":
        first = train.first_clip()  # type: ignore[attr-defined]
        camera = first.camera.to_dict()
        try:
            rotation = train.rotation_used()  # type: ignore[attr-defined]
        except RecipeError as error:
            raise RecipeError(f"{where} {error}") from None
        if phase.table.get("test_world"):
            specs["test_world"] = _closed_loop_test(phase.table, recipe, camera, where)
    else:
        camera = train.camera().to_dict()  # type: ignore[attr-defined]
    if index != len(recipe.phases) - 1:  # shrinkage of best.json alone: only the last phase gives best.json
        specs.pop("train_best", None)
    return PhasePlan(index, phase.evaluation, phase.generations, specs, cls.objectives, cls.details, camera, rotation)


def _closed_loop_test(table: dict, recipe: Recipe, camera: dict, where: str) -> EvaluationSpec:
    """The goal-reaching test of an imitation phase's best.json (``test_world``), at its camera."""
    goal = spec_class("goal")
    values = {**{k: key.default for k, key in goal.TABLE.items()}, "world": table["test_world"],
              "courses": list(table["test_courses"]), "size": [camera["width"], camera["height"]],
              "hfov": float(camera.get("hfov_deg", 100.0))}
    goal.check(values, recipe, f"{where} test_world")
    return goal.plan(values, recipe, f"{where} test_world")["train"]


def prepare(recipe: Recipe) -> Plan:
    """Resolve grammars, every phase's evaluations, seeds and the engine's configuration."""
    grammars = _grammars(recipe)
    phases = [_phase_plan(recipe, k) for k in range(len(recipe.phases))]
    seeds = _seeds(recipe, grammars, recipe.structure.seeds, "[structure] seeds")
    for phase, table in zip(phases, recipe.phases):
        phase.seeds = _seeds(recipe, grammars, table.seeds, f"[[phases]] {phase.index + 1} seeds")
    seeds += phases[0].seeds  # the first phase starts with the first population
    ev = recipe.evolution
    config = engine.EvolutionConfig(
        structure=recipe.structure.kind, islands=ev.islands, population=ev.population, crossover=ev.crossover,
        mutation=ev.mutation, migration_interval=ev.migration_interval, migrants=min(ev.migrants, ev.population),
        seed=ev.seed, size_objective=recipe.objectives.size, param_mutation=ev.parameter_mutation,
        param_scale=ev.parameter_scale, init=ev.init,
        limits=Limits(recipe.structure.max_depth, recipe.structure.max_size))
    return Plan(recipe, grammars, phases, seeds, config)


def _seeds(recipe: Recipe, grammars, files: list[str], what: str) -> list[Program]:
    """The seed programs ``files`` names, checked against the recipe's structure and bounds."""
    where = f"recipe {recipe.path.name}: {what}:"
    seeds = []
    for seed_file in files:
        try:
            seed = Program.load(recipe.resolve_file(seed_file))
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
    return seeds


def _fingerprint(path: str) -> str:
    digest = hashlib.blake2b(digest_size=16)
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _datasets(plan: Plan) -> dict[str, str]:
    """Every dataset a phase reads, with its fingerprint (resume refuses a changed one)."""
    paths = {spec.path for phase in plan.phases for spec in phase.specs.values() if getattr(spec, "path", "")}
    return {path: _fingerprint(path) for path in sorted(paths)}


def _resolved_data(recipe: Recipe) -> dict:
    data = json.loads(json.dumps(recipe.data))
    if data["dataset"]["path"]:
        data["dataset"]["path"] = str(recipe.resolve(data["dataset"]["path"]))
    for phase in data["phases"]:
        if phase.get("path"):
            phase["path"] = str(recipe.resolve(phase["path"]))
    for key in ("grammar", "detection_grammar"):
        if data["structure"][key]:
            data["structure"][key] = recipe.resolve_file(data["structure"][key])
    data["structure"]["seeds"] = [recipe.resolve_file(s) for s in data["structure"]["seeds"]]
    for phase in data["phases"]:
        phase["seeds"] = [recipe.resolve_file(s) for s in phase.get("seeds", [])]
    return data


def default_run_dir(recipe: Recipe) -> Path:
    """``runs/<name>``, or ``runs/<name>-2``... when taken."""
    base = Path(recipe.output.dir) if recipe.output.dir else Path("runs") / recipe.name
    candidate, k = base, 2
    while candidate.exists() and any(candidate.iterdir()):
        candidate, k = base.with_name(f"{base.name}-{k}"), k + 1
    return candidate


def _measures(plan: Plan) -> list[str]:
    """The objective and detail columns of every phase, first seen first."""
    out: list[str] = []
    for phase in plan.phases:
        out += [m for m in (*phase.objectives, *phase.details) if m not in out]
    return out


# -- the engine's state in the checkpoint --------------------------------------------------------


def _checkpoint_data(state: engine.EvolutionState, validation: dict, champion: _Champion | None) -> dict:
    data = {"generation": state.generation, "phase": state.phase, "evaluations": state.evaluations,
            "islands": [{"programs": [p.to_json() for p in island.programs],
                         "objectives": island.objectives.tolist()} for island in state.islands],
            "archive": state.archive, "validation": validation,
            "best_validation": state.best_validation, "stale": state.stale}
    if champion is not None:
        data["validation_best"] = {"program": champion.program.to_json(), "objectives": list(champion.objectives),
                                   "generation": champion.generation}
    return data


@dataclass
class _Champion:
    """The phase's best front member on the validation set so far (Gagne's choice, sec. 5.3):
    it may leave the front later, as evolution goes on over-learning the training courses."""

    program: Program
    objectives: np.ndarray  # on the training set, as the front holds them
    generation: int


def _restore(path: Path, plan: Plan | None = None) -> tuple[engine.EvolutionState, dict, _Champion | None]:
    data = rundir.read_checkpoint(path)
    if plan is not None:
        _check_checkpoint(path, data, plan)
    try:
        islands = [engine.Island([Program.from_json(p) for p in i["programs"]],
                                 np.asarray(i["objectives"], np.float64)) for i in data["islands"]]
        state = engine.EvolutionState(int(data["generation"]), islands, data["archive"],
                                      float(data["best_validation"]), int(data["stale"]), int(data["phase"]),
                                      int(data["evaluations"]))
        best = data.get("validation_best")  # absent from checkpoints of runs without a validation set
        champion = _Champion(Program.from_json(best["program"]), np.asarray(best["objectives"], np.float64),
                             int(best["generation"])) if best else None
        return state, data["validation"], champion
    except (ValueError, KeyError, TypeError, AttributeError, ImitgpError) as error:
        raise RunError(f"{path}: the checkpoint is damaged ({error})") from None


def _check_checkpoint(path: Path, data: dict, plan: Plan) -> None:
    """The checkpoint fits the recipe: its generation, islands and objectives."""
    total, config = plan.recipe.total_generations, plan.config
    generation = data.get("generation")
    if not isinstance(generation, int) or not 0 <= generation <= total:
        raise RunError(f"{path}: the checkpoint is at generation {generation!r}, not one of this run's 0..{total}")
    islands = data.get("islands")
    if not isinstance(islands, list) or len(islands) != config.islands:
        raise RunError(f"{path}: the checkpoint holds {len(islands) if isinstance(islands, list) else 'no'} "
                       f"islands, the recipe {config.islands}")
    for k, island in enumerate(islands):
        objectives = island.get("objectives") if isinstance(island, dict) else None
        values = np.asarray(objectives, dtype=object) if isinstance(objectives, list) else np.empty(0)
        numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values.ravel())
        if values.ndim != 2 or len(values) != config.population or not numeric:
            raise RunError(f"{path}: the checkpoint's island {k} is damaged (its objectives are not "
                           f"{config.population} rows of numbers)")


# -- evaluation ---------------------------------------------------------------------------------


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


@dataclass
class _Context:
    """What the loop carries besides the engine's state."""

    plan: Plan
    executor: object
    history: rundir.History
    best_log: rundir.BestLog
    run_dir: Path
    validation: dict
    champion: _Champion | None
    fitted: _Fitted
    progress: Callable | None = None
    started: float = 0.0
    evaluated: int = 0
    first_generation: int = 0


def _evaluate_new(programs: list[Program], ctx: _Context, state: engine.EvolutionState,
                  phase: PhasePlan) -> dict[str, tuple[Program, Score]]:
    """Evaluate the programs not in the archive yet (each distinct one once) on the phase's
    training set. Returns, for each newly archived hash, the program kept and its score."""
    todo: dict[str, Program] = {}
    for p in programs:
        if not (p.hash in state.archive and p.hash in ctx.fitted) and p.hash not in todo:
            todo[p.hash] = p
    results = ctx.executor.evaluate(list(todo.values()), phase.key("train"), fit=True) if todo else []
    out = {}
    for (key, program), result in zip(todo.items(), results):
        kept = Program.from_json(result.program) if result.program is not None else program
        fresh = key not in state.archive
        if fresh:
            state.archive[key] = engine.objective_vector(result.objectives, phase.objectives, kept.size,
                                                         ctx.plan.config)
            state.evaluations += 1
            out[key] = (kept, result)
        state.archive.setdefault(kept.hash, state.archive[key])
        ctx.fitted.keep(key, kept)
        ctx.fitted.keep(kept.hash, kept)
    ctx.evaluated += len(out)
    return out


def _kept(programs: list[Program], fitted: _Fitted) -> list[Program]:
    return [fitted.get(p.hash, p) for p in programs]


def _ranks(objectives: np.ndarray) -> np.ndarray:
    from imitgp.evolve import nsga2

    return nsga2.non_dominated_sort(objectives)


def _criterion(plan: Plan, phase: PhasePlan) -> Callable[[np.ndarray], float]:
    """The selection criterion of a phase on an objective vector: one objective, or their sum."""
    select = plan.recipe.objectives.select if phase is plan.last else ""
    if select == "sum":
        count = len(phase.objectives)
        return lambda v: float(np.sum(v[:count]))
    name = select or spec_class(phase.evaluation).select
    column = phase.objectives.index(name)
    return lambda v: float(v[column])


def _select(front: list[tuple[Program, np.ndarray]], key, validation: dict | None = None,
            count: int = 0) -> tuple[Program, np.ndarray]:
    """The front member with the lowest criterion ``key``: on its validation scores when
    ``validation`` (hash -> scores, the first ``count`` the objectives) is given, training
    ones breaking ties; on its training scores otherwise. A member that failed on the
    validation clips (NaN) is chosen last."""
    if validation:
        return min(front, key=lambda item: (_on_validation(validation, key, count, item[0]), key(item[1]),
                                            item[0].size, item[0].hash))
    return min(front, key=lambda item: (key(item[1]), item[0].size, item[0].hash))


def _on_validation(validation: dict, key, count: int, program: Program) -> float:
    """The criterion on ``program``'s validation scores; inf when it has none or failed there."""
    scores = validation.get(program.hash)
    value = key(np.asarray(scores[:count], float)) if scores is not None else math.inf
    return value if math.isfinite(value) else math.inf


# -- the run ------------------------------------------------------------------------------------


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
    RecipeError, RunError, DatasetError, GrammarError, WorldError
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
    datasets = _datasets(plan)
    if resume is not None:
        run_dir = Path(resume)
        recorded = _check_resume(run_dir, recipe, datasets)
        _check_seeds(run_dir, plan, recorded)
        state, validation_scores, champion = _restore(run_dir / "checkpoint.json", plan)
    else:
        run_dir = Path(out) if out is not None else default_run_dir(recipe)
        if run_dir.exists() and any(run_dir.iterdir()):
            raise RunError(f"{run_dir}: exists and is not empty; choose another --out, or --resume it")
        run_dir.mkdir(parents=True, exist_ok=True)
        (run_dir / "recipe.toml").write_text(to_toml(_resolved_data(recipe)))
        state, validation_scores, champion = None, {}, None
    history = rundir.History(run_dir / "history.parquet", _measures(plan))
    best_log = rundir.BestLog(run_dir / "best-by-generation.jsonl")
    run_info = _run_info(plan, recipe, datasets)
    if resume is not None and (run_dir / "run.json").is_file():
        run_info = {**rundir.read_json(run_dir / "run.json"), "status": "running", "resumed": time.time()}
        history.load(state.generation, state.phase)
        best_log.load(state.generation, state.phase)
    if "baselines" not in run_info:
        _baselines(plan, run_info)
    for phase, recorded in zip(plan.phases, run_info.get("phases", [])):
        phase.baselines = recorded.get("baselines")
    rundir.write_json(run_dir / "run.json", run_info)
    executor = None
    try:
        executor = make_executor(recipe.executor.kind, plan.specs, workers=recipe.executor.workers,
                                 address=recipe.executor.address or None,
                                 time_limit=recipe.executor.time_limit or None)
        try:
            ctx = _Context(plan, executor, history, best_log, run_dir, validation_scores, champion,
                           _Fitted(8 * plan.config.islands * plan.config.population), progress)
            state = _loop(ctx, state)
            best = _finish(ctx, state, run_info)
        finally:
            executor.close()
    except KeyboardInterrupt:
        run_info["status"] = "interrupted"
        if executor is not None:
            run_info.update(faults=executor.faults, cache=executor.cache_stats.totals())
        rundir.write_json(run_dir / "run.json", run_info)
        last = _last_generation(run_dir)
        if last == "none":
            raise RunInterrupted(f"interrupted before the initial population was evaluated; nothing to "
                                 f"resume in {run_dir} (start again)") from None
        again = f"imitgp evolve {recipe_path} --resume {run_dir}" + (f" --seed {seed}" if seed is not None else "")
        raise RunInterrupted(f"interrupted; the checkpoint holds generation {last}: continue with: {again}") from None
    except BaseException:
        run_info["status"] = "failed"
        rundir.write_json(run_dir / "run.json", run_info)
        raise
    run_info.update(status="finished", finished=time.time(), generations=state.generation,
                    evaluations=state.evaluations, faults=executor.faults, cache=executor.cache_stats.totals(),
                    best={key: best.get(key) for key in (*plan.last.objectives, "size", "validation", "test")})
    rundir.write_json(run_dir / "run.json", run_info)
    return run_dir


def _drop_new_defaults(before: dict, current: dict) -> None:
    """Keys of ``current`` that a run recorded before they existed does not hold, where they
    have the value giving the behaviour the run had (the default, but for the keys in
    :func:`_behaviour_before`): not a difference for resuming."""
    for section, keys in SCHEMA.items():
        if not section or not isinstance(before.get(section), dict) or not isinstance(current.get(section), dict):
            continue
        for name, key in keys.items():
            if name not in before[section] and name in current[section] and \
                    current[section][name] == _behaviour_before(section, name, before, key.default):
                del current[section][name]
    if isinstance(before.get("phases"), list) and isinstance(current.get("phases"), list):
        for old, new in zip(before["phases"], current["phases"]):
            if isinstance(old, dict) and isinstance(new, dict) and "seeds" not in old and new.get("seeds") == []:
                del new["seeds"]  # [[phases]] seeds came later; none is what such a run did


def _behaviour_before(section: str, name: str, before: dict, default):
    """The value of a key that a run recorded before the key existed behaved as."""
    if (section, name) == ("learning", "shrinkage_on") and before[section].get("shrinkage", "none") != "none":
        return "every"  # shrinkage then applied to every program evolution scored
    return default


def _check_seeds(run_dir: Path, plan: Plan, run_info: dict) -> None:
    """A phase's seeds are read when it starts: a resumed run must find the same programs
    (``run_info``: the run's run.json as read by :func:`_check_resume`)."""
    recorded = run_info.get("phases")
    for phase, before in zip(plan.phases, recorded if isinstance(recorded, list) else []):
        was = before.get("seeds", []) if isinstance(before, dict) else []
        if was != [seed.hash for seed in phase.seeds]:
            raise RunError(f"{run_dir}: the seeds of phase {phase.index + 1} changed since the run started "
                           "(another program in a seed file); resume with the same ones")


def _check_resume(run_dir: Path, recipe: Recipe, datasets: dict[str, str]) -> dict:
    """Refuse to resume with another recipe, seed or dataset; return the run's run.json ({} when absent)."""
    stored = run_dir / "recipe.toml"
    if not stored.is_file():
        raise RunError(f"{run_dir}: not a run directory (no recipe.toml)")
    try:
        before = tomllib.loads(stored.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as error:
        raise RunError(f"{stored}: unreadable ({error})") from None
    current = json.loads(json.dumps(_resolved_data(recipe)))
    previous = run_dir / "run.json"
    recorded_info = rundir.read_json(previous) if previous.is_file() else {}
    old_recipe = recorded_info.get("recipe") if isinstance(recorded_info.get("recipe"), str) else None
    # the project moved or copied with its run (the files stay beside the recipe): the same run
    _relative_paths(before, Path(old_recipe).parent if old_recipe else stored.parent)
    _relative_paths(current, recipe.path.parent)
    for data in (before, current):  # where evaluations run does not change the run
        data.pop("executor", None)
        data.get("output", {}).pop("dir", None)
    _drop_new_defaults(before, current)
    if before != current:
        raise RunError(f"{run_dir}: was run with another recipe or seed than {recipe.path.name}; "
                          "resume with the same ones (and the same --seed and --set)")
    recorded = recorded_info.get("datasets") or {}
    if isinstance(recorded, dict) and recorded:
        known = set(recorded.values())
        for path, fingerprint in datasets.items():
            if fingerprint not in known:
                raise RunError(f"{run_dir}: the dataset {path} changed since the run started; "
                               "its objectives would not compare")
    return recorded_info


def _relative_paths(data: dict, base: Path) -> None:
    """The file paths of resolved recipe ``data`` made relative to ``base`` (its folder), in place."""
    def relative(value):
        return os.path.relpath(value, base) if isinstance(value, str) and os.path.isabs(value) else value

    if isinstance(data.get("dataset"), dict):
        data["dataset"]["path"] = relative(data["dataset"].get("path"))
    for phase in data.get("phases") or []:
        if isinstance(phase, dict) and phase.get("path"):
            phase["path"] = relative(phase["path"])
        if isinstance(phase, dict) and isinstance(phase.get("seeds"), list):
            phase["seeds"] = [relative(seed) for seed in phase["seeds"]]
    structure = data.get("structure")
    if isinstance(structure, dict):
        for key in ("grammar", "detection_grammar"):
            structure[key] = relative(structure.get(key))
        if isinstance(structure.get("seeds"), list):
            structure["seeds"] = [relative(seed) for seed in structure["seeds"]]


def _run_info(plan: Plan, recipe: Recipe, datasets: dict[str, str]) -> dict:
    info = {"imitgp": __version__, "recipe": str(recipe.path), "name": recipe.name, "seed": plan.config.seed,
            "datasets": datasets, "phases": [phase.describe() for phase in plan.phases],
            "limits": {k: list(v) for k, v in recipe.limits_dict.items()},
            "populations": _population_count(plan), "camera": plan.last.camera,
            "status": "running", "started": time.time()}
    imitation = [p for p in plan.phases if p.evaluation == "imitation"]
    if imitation:  # the last imitation phase's sets, for tools that read clips
        phase = imitation[-1]
        train = phase.specs["train"]
        info.update(dataset=train.path, dataset_blake2=datasets.get(train.path),  # type: ignore[attr-defined]
                    rotation=phase.rotation,
                    learning={"coefficients": train.fit.coefficients, "scaling": train.fit.scaling,  # type: ignore[attr-defined]
                              "folds": train.fit.folds,  # type: ignore[attr-defined]
                              "shrinkage": phase.specs.get("train_best", train).fit.shrinkage,  # type: ignore[attr-defined]
                              "shrinkage_on": plan.recipe.learning.shrinkage_on},
                    **{f"{which}_clips": [c.name for c in phase.specs[which].clips] if which in phase.specs else []  # type: ignore[attr-defined]
                       for which in ("train", "validation", "test")})
    return info


def _population_count(plan: Plan) -> dict:
    """How many populations the run evaluates (docs/evolution.md, "What a run evaluates")."""
    config = plan.config
    total = plan.recipe.total_generations
    changes = len(plan.phases) - 1  # a phase change re-evaluates the population
    return {"islands": config.islands, "population": config.population, "generations": total,
            "at_most_evaluations": config.islands * config.population * (total + 1 + changes)}


def _baselines(plan: Plan, run_info: dict) -> None:
    """Fit the baselines of every imitation phase on its training clips; score them on its sets."""
    run_info["baselines"] = None
    if not plan.recipe.baselines.enabled:
        return
    from imitgp.evaluate.baselines import fit_baselines

    for phase, described in zip(plan.phases, run_info["phases"]):
        if phase.evaluation != "imitation":
            continue
        clips = {which: spec.load() for which, spec in phase.specs.items()  # type: ignore[attr-defined]
                 if which in ("train", "validation", "test")}  # not test_world: a goal evaluation
        fitted = fit_baselines(clips["train"], ridge_width=plan.recipe.baselines.ridge_width,
                               limits=phase.specs["train"].limits)  # type: ignore[attr-defined]
        scores: dict = {"fitted": fitted.describe()}
        for which, chosen in clips.items():
            scores[which] = {name: {k: _finite_or_none(v) for k, v in values.items()}
                             for name, values in fitted.scores(chosen).items()}
        described["baselines"] = scores
        run_info["baselines"] = scores  # the last imitation phase's, for the summary and reports


def _last_generation(run_dir: Path) -> int | str:
    try:
        return json.loads((run_dir / "checkpoint.json").read_text())["generation"]
    except (OSError, ValueError, KeyError):
        return "none"


def _loop(ctx: _Context, state: engine.EvolutionState | None) -> engine.EvolutionState:
    plan = ctx.plan
    config, recipe = plan.config, plan.recipe
    total = recipe.total_generations
    ctx.started = time.perf_counter()
    ctx.first_generation = state.generation if state is not None else 0  # for the time-left estimate
    for island in state.islands if state is not None else []:
        for program in island.programs:
            ctx.fitted.keep(program.hash, program)
    if state is None:
        phase = plan.phases[0]
        islands = engine.initial_population(config, plan.grammars, plan.seeds)
        state = engine.EvolutionState(0, [])
        results = _evaluate_new([p for island in islands for p in island], ctx, state, phase)
        for i, programs in enumerate(islands):
            objectives = np.asarray([state.archive[p.hash] for p in programs], np.float64)
            state.islands.append(engine.Island(_kept(programs, ctx.fitted), objectives))
            _record(ctx, i, programs, _ranks(objectives), results, 0, phase.index)
        _after_generation(ctx, state, False)
    patience = recipe.objectives.early_stopping
    while state.generation < total and not (patience and state.stale >= patience):
        phase = plan.phase_at(state.generation + 1)
        if phase.index != state.phase:
            _enter_phase(ctx, state, phase)
            continue
        offspring = engine.breed(state, config, plan.grammars)
        results = _evaluate_new([p for children in offspring for p in children], ctx, state, phase)
        generation = state.generation + 1
        for i, children in enumerate(offspring):
            combined = np.vstack([state.islands[i].objectives, [state.archive[c.hash] for c in children]])
            _record(ctx, i, children, _ranks(combined)[len(state.islands[i].programs):], results, generation,
                    phase.index)
        offspring = [_kept(children, ctx.fitted) for children in offspring]
        engine.survive(state, offspring, config)
        _after_generation(ctx, state, engine.migrate(state, config))
    return state


def _record(ctx: _Context, island: int, programs: list[Program], ranks: np.ndarray, results: dict,
            generation: int, phase: int) -> None:
    """History rows of the programs first evaluated now (``ranks``: theirs in the island)."""
    for program, rank in zip(programs, ranks):
        if program.hash in results:
            kept, result = results.pop(program.hash)
            ctx.history.add(generation, island, phase, "train", kept, result, int(rank), program.hash)


def _enter_phase(ctx: _Context, state: engine.EvolutionState, phase: PhasePlan) -> None:
    """A new phase: its seeds put in, the whole population re-evaluated under its objectives,
    a fresh archive."""
    engine.inject(state, phase.seeds)
    state.phase, state.archive = phase.index, {}
    state.best_validation, state.stale = math.inf, 0
    ctx.validation.clear()
    ctx.champion = None
    ctx.fitted.clear()
    programs = [p for island in state.islands for p in island.programs]
    results = _evaluate_new(programs, ctx, state, phase)
    for i, island in enumerate(state.islands):
        objectives = np.asarray([state.archive[p.hash] for p in island.programs], np.float64)
        _record(ctx, i, island.programs, _ranks(objectives), results, state.generation, phase.index)
        island.programs = _kept(island.programs, ctx.fitted)
        island.objectives = objectives
    _after_generation(ctx, state, False)


def _after_generation(ctx: _Context, state: engine.EvolutionState, migrated: bool) -> None:
    _validate(ctx, state)
    _save(ctx, state)
    _report(ctx, state, migrated)


def _validate(ctx: _Context, state) -> None:
    """Score the front on the phase's validation set; track its best member so far (for early
    stopping, and as a candidate for best.json)."""
    plan = ctx.plan
    phase = plan.phases[state.phase]
    if "validation" not in phase.specs:
        return
    front = engine.front_of(state)
    if not front:
        state.stale += 1
        return
    _validate_front(ctx, state, front)
    key, count = _criterion(plan, phase), len(phase.objectives)
    program, values = _select(front, key, ctx.validation, count)
    best = _on_validation(ctx.validation, key, count, program)  # inf: failed on validation
    if best < state.best_validation - 1e-9:
        state.best_validation, state.stale = best, 0
        ctx.champion = _Champion(program, np.array(values, np.float64), state.generation)  # a copy: migration
        # writes the islands' objective rows in place
    else:
        state.stale += 1


def _validate_front(ctx: _Context, state, front: list) -> None:
    """Score on the validation clips the members of ``front`` not scored there yet."""
    phase = ctx.plan.phases[state.phase]
    todo = [p for p, _ in front if p.hash not in ctx.validation]
    scores = ctx.executor.evaluate(todo, phase.key("validation")) if todo else []
    for program, result in zip(todo, scores):
        ctx.validation[program.hash] = _scores(phase, result)
        ctx.history.add(state.generation, -1, phase.index, "validation", program, result, 0)


def _scores(phase: PhasePlan, score: Score) -> list[float]:
    """A score's objectives, then its details (NaN where missing), in the phase's order."""
    return [score.objectives[n] for n in phase.objectives] + [score.details.get(d, math.nan) for d in phase.details]


def _save(ctx: _Context, state) -> None:
    ctx.history.write()  # first: on resume, rows past the checkpoint are dropped from both
    phase = ctx.plan.phases[state.phase]
    ctx.best_log.add(state.generation, state.phase, phase.objectives, _criterion(ctx.plan, phase), state.islands)
    rundir.write_checkpoint(ctx.run_dir / "checkpoint.json", _checkpoint_data(state, ctx.validation, ctx.champion))
    _write_front(ctx, state)


def _named(names, values) -> dict:
    """Objectives (and details) as JSON: null where the program failed."""
    return {name: _finite_or_none(value) for name, value in zip(names, values)}


def _program_record(ctx: _Context, state, program: Program, values, extra: dict | None = None,
                    validation: list | None = None) -> Program:
    plan, phase = ctx.plan, ctx.plan.phases[state.phase]
    objectives = {**_named(phase.objectives, values), "size": program.size}
    if validation is None:
        validation = ctx.validation.get(program.hash)
    if validation is not None:  # null where the program failed on the validation set
        objectives["validation"] = _named((*phase.objectives, *phase.details), validation)
    objectives.update(extra or {})
    provenance = {"run": str(ctx.run_dir.resolve()), "recipe": str(plan.recipe.path),
                  "generation": state.generation, "seed": plan.config.seed, "hash": program.hash,
                  "phase": phase.index, "evaluation": phase.evaluation,
                  **_sets_provenance(phase, plan.recipe)}
    return program.replace(grammar=program.grammar or plan.grammars["command"].name, camera=phase.camera,
                           objectives=objectives, provenance=provenance)


def _sets_provenance(phase: PhasePlan, recipe: Recipe) -> dict:
    """What ``eval``, ``inspect`` and ``report`` need to score the program on the same data."""
    if phase.evaluation == "imitation":
        train = phase.specs["train"]
        ranges = {which: [{"name": c.name, "start_ns": c.start_ns, "end_ns": c.end_ns, "frames": c.frames}
                          for c in phase.specs[which].clips] if which in phase.specs else []  # type: ignore[attr-defined]
                  for which in ("train", "validation", "test")}
        return {"dataset": train.path, "rotation": phase.rotation,  # type: ignore[attr-defined]
                "train_clips": [c["name"] for c in ranges["train"]],
                "validation_clips": [c["name"] for c in ranges["validation"]],
                "test_clips": [c["name"] for c in ranges["test"]], "clip_ranges": ranges,
                "clip_size": list(train.size) if train.size else None,  # type: ignore[attr-defined]
                "clip_seconds": recipe.phases[phase.index].table.get("clip_seconds", 0.0)}
    return {"world": {which: spec.describe() for which, spec in phase.specs.items()}}


def _finite_or_none(value: float) -> float | None:
    return float(value) if value is not None and math.isfinite(value) else None


def _write_front(ctx: _Context, state) -> list:
    front = engine.front_of(state)
    records = [_program_record(ctx, state, p, v).to_json() for p, v in sorted(front, key=lambda item: tuple(item[1]))]
    rundir.write_front(ctx.run_dir / "front.json", state.generation, state.phase, records)
    return front


def _finish(ctx: _Context, state, run_info: dict) -> dict:
    """Select ``best.json``, score it once on the test set, write it; returns its objectives."""
    plan, phase = ctx.plan, ctx.plan.phases[state.phase]
    front = engine.front_of(state)
    if not front:
        raise RunError(f"{ctx.run_dir}: every program failed to evaluate; see history.parquet's error column")
    on_validation = plan.recipe.objectives.select_on == "validation" and "validation" in phase.specs
    on_front = {p.hash for p, _ in front}
    champion = ctx.champion if on_validation else None
    if on_validation:
        _validate_front(ctx, state, front)  # normally done already, after the last generation
        if champion is not None and champion.program.hash not in on_front:
            front = [*front, (champion.program, champion.objectives)]  # best on validation, off the front now
    best, values = _select(front, _criterion(plan, phase), ctx.validation if on_validation else None,
                           len(phase.objectives))
    off_front = best.hash not in on_front  # only the champion can be
    # its details (per-frame RMSEs, courses reached) and per clip or course, on the training set again
    # ("train_best": fitted once more, with the shrinkage evolution did not score; docs/learning.md)
    shrunk = "train_best" in phase.specs
    (again,) = ctx.executor.evaluate([best], phase.key("train_best" if shrunk else "train"), fit=True)
    validation = None  # the shrunk best.json's own (a program's hash leaves out its scaling)
    if shrunk and again.error:
        ctx.executor.faults.append(f"{phase.key('train_best')}: best.json could not be fitted with shrinkage "
                                   f"({again.error}); it is kept as evolution scored it")
        (again,) = ctx.executor.evaluate([best], phase.key("train"), fit=True)
    elif shrunk and again.program is not None:
        best = Program.from_json(again.program)
        values = np.array([again.objectives[n] for n in phase.objectives], float)
        if "validation" in phase.specs:
            (scored,) = ctx.executor.evaluate([best], phase.key("validation"))
            validation = _scores(phase, scored)
    extra: dict = {d: _finite_or_none(again.details.get(d, math.nan)) for d in phase.details}
    extra["train_parts"] = again.parts
    if "test" in phase.specs:
        (result,) = ctx.executor.evaluate([best], phase.key("test"))
        extra["test"] = _named((*phase.objectives, *phase.details), _scores(phase, result))
        extra["test_parts"] = result.parts
    if "test_world" in phase.specs:
        (driven,) = ctx.executor.evaluate([best], phase.key("test_world"))
        extra["test_world"] = {**{k: _finite_or_none(v) for k, v in driven.objectives.items()},
                               **{k: _finite_or_none(v) for k, v in driven.details.items()},
                               "world": phase.specs["test_world"].world,  # type: ignore[attr-defined]
                               "courses": driven.parts}
    if phase.baselines:
        extra["baselines"] = {which: scores for which, scores in phase.baselines.items() if which != "fitted"}
    record = _program_record(ctx, state, best, values, extra, validation)
    chosen = {"selected_on": "validation" if on_validation else "train"}
    if off_front:
        chosen["selected_from"] = (f"the front of generation {champion.generation} "  # type: ignore[union-attr]
                                   f"(phase {phase.index + 1})")
    record = record.replace(provenance={**record.provenance, **chosen})
    record.save(ctx.run_dir / "best.json")
    return dict(record.objectives)


def _report(ctx: _Context, state, migrated: bool) -> None:
    if ctx.progress is None:
        return
    plan = ctx.plan
    phase = plan.phases[state.phase]
    elapsed = time.perf_counter() - ctx.started
    total = plan.recipe.total_generations
    done = max(state.generation - ctx.first_generation, 1)  # generations run in this session
    count = len(phase.objectives)
    best = []
    for island in state.islands:
        finite = island.objectives[np.isfinite(island.objectives).all(axis=1)]
        best.append(tuple(float(v) for v in finite[:, :count].min(axis=0)) if len(finite) else (math.nan,) * count)
    left = elapsed / done * (total - state.generation) if state.generation else math.nan
    ctx.progress(GenerationReport(state.generation, total, state.phase, phase.objectives, best, state.evaluations,
                                  ctx.evaluated / elapsed if elapsed > 0 else 0.0, left, len(engine.front_of(state)),
                                  state.best_validation if math.isfinite(state.best_validation) else None,
                                  migrated, _targets(phase),
                                  ctx.executor.cache_stats.totals().get(phase.key("train")),
                                  len(ctx.executor.faults)))


def _targets(phase: PhasePlan) -> dict | None:
    baselines = phase.baselines or {}
    for which in ("validation", "train"):
        if baselines.get(which):
            return {"set": which, **baselines[which]}
    return None
