"""Experiment recipes (TOML): what to evolve on, how, and where the run goes.

A recipe has the tables ``[dataset]``, ``[structure]``, ``[evolution]``,
``[learning]``, ``[limits]``, ``[objectives]``, ``[baselines]``, ``[executor]``,
``[output]`` and a list ``[[phases]]``; every key has a default (see :data:`SCHEMA`;
``docs/evolution.md`` and ``docs/learning.md`` explain them). Paths inside a recipe
are relative to the recipe file. Loading checks every key and type and that the
dataset, grammars and seed programs exist; an error is one line naming the file
and the key, with a suggestion for a misspelt key.
"""

from __future__ import annotations

import copy
import difflib
import json
import math
import os
import tomllib
from pathlib import Path
from types import SimpleNamespace
from typing import Any

from imitgp.errors import RecipeError
from imitgp.evaluate.evaluation import KINDS, Key, list_of, spec_class
from imitgp.evaluate.fitting import SHRINKAGE_RULES, SHRINKAGE_TARGETS
from imitgp.program import shipped
from imitgp.program.structures import STRUCTURES

__all__ = ["SCHEMA", "Recipe", "load_recipe", "parse_override", "schema_markdown", "to_toml"]

_INT, _FLOAT, _STR, _BOOL = int, float, str, bool


def _list(of: type) -> tuple:
    return list_of(of)


SCHEMA: dict[str, dict[str, Key]] = {
    "": {
        "name": Key(_STR, "", "Name of the experiment (default: the file name)."),
        "description": Key(_STR, "", "What the experiment is for."),
    },
    "structure": {
        "kind": Key(_STR, "command", "Controller structure.", choices=tuple(STRUCTURES)),
        "grammar": Key(_STR, "", "Grammar of the command tree: a file, relative to the recipe, or a shipped "
                                 "name (command, free, restricted-command, command-morphology; default: "
                                 "by structure)."),
        "detection_grammar": Key(_STR, "", "Grammar of the detection tree (restricted only; default "
                                           "restricted-detection)."),
        "max_depth": Key(_INT, 8, "Depth bound of every tree (primitive nodes).", minimum=2, maximum=64),
        "max_size": Key(_INT, 40, "Size bound of every tree (nodes).", minimum=2, maximum=10000),
        "seeds": Key(_list(str), [], "Programs injected into the first population: files, relative to the "
                                     "recipe, or shipped names (reference-flow-balance, "
                                     "reference-flow-balance-free, reference-flow-balance-restricted)."),
    },
    "evolution": {
        "islands": Key(_INT, 4, "Number of islands (ring).", minimum=1, maximum=1000),
        "population": Key(_INT, 100, "Individuals per island.", minimum=4, maximum=100000),
        "generations": Key(_INT, 100, "Generations (when [[phases]] give none).", minimum=0, maximum=1000000),
        "crossover": Key(_FLOAT, 0.8, "Crossover rate.", minimum=0.0),
        "mutation": Key(_FLOAT, 0.01, "Mutation probability per non-terminal node.", minimum=0.0),
        "parameter_mutation": Key(_FLOAT, 0.0, "Beyond the paper: probability per node of a small step "
                                               "of its parameters (0: the paper's subtree mutation only).",
                                  minimum=0.0),
        "parameter_scale": Key(_FLOAT, 0.1, "Size of a parameter step, in standard deviations (normal) or "
                                            "half ranges (uniform).", minimum=0.0),
        "init": Key(_STR, "grow", "First population: grow (the paper: every rule that fits the depth, with "
                                  "its probability) or ramped (ramped half-and-half under the grammar: depth "
                                  "bounds 3..max_depth, full and grow alternately).", choices=("grow", "ramped")),
        "migration_interval": Key(_INT, 10, "Generations between migrations.", minimum=1),
        "migrants": Key(_INT, 5, "Migrants sent to the next island.", minimum=0),
        "seed": Key(_INT, 1, "Random seed: the same recipe and seed give the same run.", minimum=0,
                    maximum=2**63 - 1),
    },
    "learning": {
        "coefficients": Key(_BOOL, True, "Fit the coefficients of the window integrals an output sums "
                                         "(through add/subtract/temporalRegularize) by least squares on the "
                                         "training clips, and keep them (Lamarckian local optimisation)."),
        "scaling": Key(_BOOL, True, "Linear scaling of each output (Keijzer 2003): slope and offset fitted "
                                    "by least squares on the training clips, stored in the program."),
        "shrinkage": Key(_STR, "none", "Pull each output's scaling toward the training mean by a fraction "
                                         "chosen on the held-out clips (needs scaling and folds): median (the "
                                         "least median clip error), mean (one-standard-error rule on the mean "
                                         "clip error) or none.", choices=SHRINKAGE_RULES),
        "shrinkage_on": Key(_STR, "best", "Which programs shrinkage applies to: best (best.json alone, "
                                          "once, after it is chosen, when the last phase imitates; evolution "
                                          "scores the full lines) or every (every program evolution scores, "
                                          "in its objectives).",
                            choices=SHRINKAGE_TARGETS),
        "folds": Key(_INT, 8, "Score what is fitted out of fold: the training clips in this many contiguous "
                              "groups, each predicted by the fit on the others (0 or 1: in-sample scores).",
                     minimum=0),
    },
    "limits": {
        "forward": Key(_list(float), [-100.0, 100.0], "The robot's forward speed limits [lo, hi], cm/s: "
                                                         "commands are clipped to them."),
        "yaw": Key(_list(float), [-180.0, 180.0], "The robot's yaw rate limits [lo, hi], deg/s."),
    },
    "baselines": {
        "enabled": Key(_BOOL, True, "Fit the constant predictor and ridge BC on the training clips and "
                                    "score them beside the evolved program."),
        "ridge_width": Key(_INT, 16, "Width in pixels of the frames ridge BC reads (height by aspect).",
                           minimum=1),
    },
    "objectives": {
        "size": Key(_BOOL, False, "Add program size as a third objective (against bloat)."),
        "select": Key(_STR, "", "best.json: the front member with the lowest of this objective of the last "
                                "phase (Y, F; G, C) or of their sum (sum); default: the evaluation's own "
                                "(imitation Y, goal reaching G)."),
        "select_on": Key(_STR, "train", "best.json: the front member chosen by its scores on the training "
                                        "clips, or on the validation clips (when the run has them; its "
                                        "validation scores are then optimistic).",
                         choices=("train", "validation")),
        "early_stopping": Key(_INT, 0, "Stop when the front's best validation score has not improved "
                                       "for this many generations (0: never).", minimum=0),
    },
    "executor": {
        "kind": Key(_STR, "process", "Where evaluations run.", choices=("serial", "process", "ray")),
        "workers": Key(_INT, 0, "Worker processes or Ray actors (0: all cores).", minimum=0),
        "cache_mb": Key(_INT, 1024, "Subtree cache per worker, MB: scalar series, window means, images and "
                                    "flows of subtrees seen before (0: none).", minimum=0),
        "time_limit": Key(_FLOAT, 0.0, "Per-evaluation time limit, s: a program past it is tried once more, "
                                       "then scored worst (0: none).", minimum=0.0),
        "address": Key(_STR, "", "kind = \"ray\": the cluster to join (ray start --head prints it; "
                                 "empty: start one on this machine)."),
    },
    "output": {
        "dir": Key(_STR, "", "Run directory (default: runs/<name>), relative to the current directory."),
    },
}
PHASE_KEYS: dict[str, Key] = {
    "evaluation": Key(_STR, "imitation", "Evaluation of the phase: imitation (of the [dataset]) or goal "
                                         "(reaching vs contact in the [goal] world).", choices=tuple(KINDS)),
    "generations": Key(_INT, 0, "Generations of the phase.", minimum=0, maximum=1000000),
    "seeds": Key(_list(str), [], "Programs put into the population when the phase starts, each in place of the "
                                 "worst of its island (files, relative to the recipe, or shipped names; the first "
                                 "phase's join [structure] seeds)."),
}
"""Every ``[[phases]]`` table; it may also set any key of its evaluation's table
(``[dataset]`` for imitation, ``[goal]`` for goal reaching), for that phase only."""


def _evaluation_tables() -> dict[str, dict[str, Key]]:
    """Each evaluation's recipe table (``dataset``, ``goal``) with its keys."""
    return {spec_class(kind).table: dict(spec_class(kind).TABLE) for kind in KINDS}


# The evaluation tables come first, as recipes are read (and as docs list them).
SCHEMA = {"": SCHEMA[""], **_evaluation_tables(), **{k: v for k, v in SCHEMA.items() if k}}


def _type_name(kind: Any) -> str:
    if isinstance(kind, tuple):
        return f"a list of {_type_name(kind[1])}s"
    return {int: "an integer", float: "a number", str: "a string", bool: "true or false"}[kind]


def _check_value(where: str, key: str, spec: Key, value: Any) -> Any:
    kind = spec.kind
    if isinstance(kind, tuple):
        if not isinstance(value, list) or not all(_is(kind[1], v) for v in value):
            raise RecipeError(f"{where} {key} must be {_type_name(kind)}, got {value!r}")
        return list(value)
    if not _is(kind, value):
        raise RecipeError(f"{where} {key} must be {_type_name(kind)}, got {value!r}")
    value = float(value) if kind is float else value
    if kind is float and not math.isfinite(value):
        raise RecipeError(f"{where} {key} must be a finite number, got {value!r}")
    if spec.choices and value not in spec.choices:
        raise RecipeError(f"{where} {key} must be one of {', '.join(spec.choices)}, got {value!r}")
    if spec.minimum is not None and value < spec.minimum:
        raise RecipeError(f"{where} {key} must be at least {spec.minimum:g}, got {value!r}")
    if spec.maximum is not None and value > spec.maximum:
        raise RecipeError(f"{where} {key} must be at most {spec.maximum:g}, got {value!r}")
    return value


def _is(kind: type, value: Any) -> bool:
    if kind is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if kind is int:
        return isinstance(value, int) and not isinstance(value, bool)
    return isinstance(value, kind)


def _unknown(where: str, key: str, known: list[str]) -> RecipeError:
    close = difflib.get_close_matches(key, known, n=1)
    hint = f"; did you mean {close[0]}?" if close else f" (keys: {', '.join(known)})"
    return RecipeError(f"{where} {key} is not a key{hint}")


class Recipe:
    """A checked recipe: ``recipe.evolution.islands`` etc.; paths resolved.

    Attributes
    ----------
    path : Path
        The recipe file.
    data : dict
        Every table with every key (defaults filled in), as written to the run.
    phases : list of SimpleNamespace
        Each with ``evaluation``, ``generations`` and ``table`` (its evaluation's table
        with the phase's own values over it).
    """

    def __init__(self, path: Path, data: dict[str, Any]) -> None:
        self.path = path
        self.data = data
        for section in SCHEMA:
            if section:
                setattr(self, section, SimpleNamespace(**data[section]))
        self.name: str = data["name"]
        self.description: str = data["description"]
        self.phases = [SimpleNamespace(evaluation=p["evaluation"], generations=p["generations"], seeds=p["seeds"],
                                       table={**data[spec_class(p["evaluation"]).table],
                                              **{k: v for k, v in p.items() if k not in PHASE_KEYS}})
                       for p in data["phases"]]

    @property
    def limits_dict(self) -> dict[str, tuple[float, float]]:
        """The ``[limits]`` table as ``{output: (lo, hi)}``."""
        return {key: (float(v[0]), float(v[1])) for key, v in vars(self.limits).items()}

    def resolve(self, relative: str) -> Path:
        """A path of the recipe, relative to the recipe file."""
        path = Path(relative).expanduser()
        return path if path.is_absolute() else (self.path.parent / path).resolve()

    def resolve_file(self, value: str) -> str:
        """A grammar or program of the recipe: a file relative to the recipe, else a shipped
        name (``command``, ``reference-flow-balance``) kept as it is."""
        path = self.resolve(value)
        return value if shipped.is_name(value) and not path.exists() else str(path)

    @property
    def total_generations(self) -> int:
        return sum(p.generations for p in self.phases)

    def phase_of(self, generation: int) -> int:
        """The phase index of a generation (1-based generations; 0 is the initial population)."""
        end = 0
        for index, phase in enumerate(self.phases):
            end += phase.generations
            if generation <= end:
                return index
        return len(self.phases) - 1


def parse_override(text: str) -> tuple[str, str, Any]:
    """``"learning.folds=0"`` -> ("learning", "folds", 0): a recipe value from the command line,
    the value read as TOML (``true``, ``[0.0, 60.0]``, ``"visual"``; a bare word is a string)."""
    key, sep, raw = text.partition("=")
    section, dot, name = key.strip().partition(".")
    if not sep or not dot or not section or not name:
        raise RecipeError(f"--set {text!r}: write TABLE.KEY=VALUE, e.g. --set evolution.generations=10")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return section, name, value


def load_recipe(path: str | os.PathLike, overrides: dict[str, dict[str, Any]] | None = None) -> Recipe:
    """Read and check a recipe; ``overrides`` (``{"evolution": {"seed": 3}}``) win over the file."""
    path = Path(path)
    if not path.is_file():
        raise RecipeError(f"{path}: no such recipe file")
    try:
        raw = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as error:
        raise RecipeError(f"recipe {path.name}: not valid TOML ({error})") from None
    for section, values in (overrides or {}).items():
        if section == "":
            raw.update(values)
            continue
        if not isinstance(raw.setdefault(section, {}), dict):
            raise RecipeError(f"recipe {path.name}: [{section}] must be a table")
        raw[section].update(values)
    where_file = f"recipe {path.name}:"
    tables = [s for s in SCHEMA if s] + ["phases"]
    data: dict[str, Any] = {}
    for key, value in raw.items():
        if key in SCHEMA[""]:
            data[key] = _check_value(where_file, key, SCHEMA[""][key], value)
        elif key not in tables:
            raise _unknown(where_file, key, list(SCHEMA[""]) + tables)
    data.setdefault("name", path.stem)
    data["name"] = data["name"] or path.stem
    data.setdefault("description", "")
    for section in tables[:-1]:
        given = raw.get(section, {})
        if not isinstance(given, dict):
            raise RecipeError(f"{where_file} [{section}] must be a table")
        where = f"{where_file} [{section}]"
        for key in given:
            if key not in SCHEMA[section]:
                raise _unknown(where, key, list(SCHEMA[section]))
        data[section] = {key: _check_value(where, key, spec, given[key]) if key in given else
                         (list(spec.default) if isinstance(spec.default, list) else spec.default)
                         for key, spec in SCHEMA[section].items()}
    data["phases"] = _phases(raw.get("phases"), where_file, data["evolution"]["generations"])
    recipe = Recipe(path.resolve(), data)
    _check_files(recipe, where_file)
    return recipe


def _phases(raw: Any, where: str, generations: int) -> list[dict]:
    """The phases: the keys of PHASE_KEYS filled in, and the evaluation-table keys each one sets."""
    if raw is None:
        return [{"evaluation": "imitation", "generations": generations, "seeds": []}]
    if not isinstance(raw, list) or not raw or not all(isinstance(p, dict) for p in raw):
        raise RecipeError(f"{where} phases must be one or more [[phases]] tables")
    phases = []
    for i, phase in enumerate(raw):
        here = f"{where} [[phases]] {i + 1}"
        kind = _check_value(here, "evaluation", PHASE_KEYS["evaluation"], phase.get("evaluation", "imitation"))
        table = spec_class(kind).TABLE
        for key in phase:
            if key not in PHASE_KEYS and key not in table:
                raise _unknown(here, key, [*PHASE_KEYS, *table])
        entry = {key: _check_value(here, key, spec, phase[key]) if key in phase else copy.deepcopy(spec.default)
                 for key, spec in PHASE_KEYS.items()}
        if "generations" not in phase:
            entry["generations"] = generations
        entry.update({key: _check_value(here, key, table[key], value) for key, value in phase.items()
                      if key not in PHASE_KEYS})
        phases.append(entry)
    return phases


def _exists(recipe: Recipe, value: str, find_shipped) -> bool:
    """A file relative to the recipe, or a shipped name."""
    return recipe.resolve(value).is_file() or (shipped.is_name(value) and find_shipped(value) is not None)


def _check_together(recipe: Recipe, where: str) -> None:
    """Keys that are fine alone but not together, and names that become paths."""
    name = recipe.name
    if not name or name in (".", "..") or any(c in name for c in "/\\:") or name != name.strip():
        raise RecipeError(f"{where} name {name!r} must be a plain name (it names the folder runs/<name>): "
                          "no slashes, no '..'")
    ev = recipe.evolution
    if ev.islands > 1 and ev.migrants >= ev.population:
        raise RecipeError(f"{where} [evolution] migrants ({ev.migrants}) must be fewer than population "
                          f"({ev.population}): migrants replace the worst of each island")
    for index, phase in enumerate(recipe.phases):
        seeds = len(phase.seeds) + (len(recipe.structure.seeds) if index == 0 else 0)
        if seeds > ev.islands * (ev.population - 1):
            raise RecipeError(f"{where} [[phases]] {index + 1} seeds: {seeds} seeds for {ev.islands} island(s) of "
                              f"{ev.population}; at most {ev.population - 1} an island, so that evolved programs stay")
        if index and phase.seeds and not phase.generations:
            raise RecipeError(f"{where} [[phases]] {index + 1} seeds: the phase has no generations, so it never "
                              "starts and its seeds would not go in")
    evaluations = ev.islands * ev.population
    if evaluations > 1_000_000:
        raise RecipeError(f"{where} [evolution] islands x population = {evaluations:,} programs per generation; "
                          "at most 1,000,000")


def _check_files(recipe: Recipe, where: str) -> None:
    _check_together(recipe, where)
    for index, phase in enumerate(recipe.phases):
        spec = spec_class(phase.evaluation)
        here = f"{where} [{spec.table}]" if len(recipe.phases) == 1 else \
            f"{where} [[phases]] {index + 1} ({phase.evaluation}, [{spec.table}]):"
        spec.check(phase.table, recipe, here)
    for key in ("forward", "yaw"):
        pair = getattr(recipe.limits, key)
        if len(pair) != 2 or not all(math.isfinite(v) for v in pair) or not pair[0] < pair[1]:
            raise RecipeError(f"{where} [limits] {key} must be [lo, hi] with lo < hi, got {pair}")
    for key in ("grammar", "detection_grammar"):
        value = getattr(recipe.structure, key)
        if value and not _exists(recipe, value, shipped.grammar):
            raise RecipeError(f"{where} [structure] {key}: {recipe.resolve(value)} does not exist (shipped "
                              f"grammars: {', '.join(shipped.grammars())})")
    seed_lists = [("[structure] seeds", recipe.structure.seeds)]
    seed_lists += [(f"[[phases]] {k + 1} seeds", phase.seeds) for k, phase in enumerate(recipe.phases)]
    for what, seeds in seed_lists:
        for seed in seeds:
            if not _exists(recipe, seed, shipped.controller):
                raise RecipeError(f"{where} {what}: {recipe.resolve(seed)} does not exist (shipped "
                                  f"controllers: {', '.join(shipped.controllers())})")
    final = spec_class(recipe.phases[-1].evaluation)
    if recipe.objectives.select not in ("", "sum", *final.objectives):
        raise RecipeError(f"{where} [objectives] select {recipe.objectives.select!r} is not an objective of the "
                          f"last phase ({', '.join(final.objectives)}) or sum")
    last = recipe.phases[-1].table
    has_validation = last.get("validation") or last.get("validation_clips") or last.get("validation_courses")
    if recipe.objectives.early_stopping and not has_validation:
        raise RecipeError(f"{where} [objectives] early_stopping needs a validation set in the last phase "
                          "([dataset] validation or validation_clips; [goal] validation_courses)")
    if max(recipe.evolution.crossover, recipe.evolution.mutation, recipe.evolution.parameter_mutation) > 1:
        raise RecipeError(f"{where} [evolution] crossover, mutation and parameter_mutation are "
                          "probabilities (at most 1)")


def to_toml(data: dict[str, Any]) -> str:
    """The resolved recipe as TOML (scalars, lists of scalars, tables, the phases list)."""
    def scalar(value: Any) -> str:
        if isinstance(value, bool):
            return "true" if value else "false"
        if isinstance(value, (int, float)):
            return repr(value)
        if isinstance(value, list):
            return "[" + ", ".join(scalar(v) for v in value) + "]"
        return json.dumps(str(value))  # a JSON string is a valid TOML basic string (escapes included)

    lines = [f"{k} = {scalar(v)}" for k, v in data.items() if not isinstance(v, (dict, list)) or
             (isinstance(v, list) and k != "phases")]
    for section, values in data.items():
        if isinstance(values, dict):
            lines += ["", f"[{section}]"] + [f"{k} = {scalar(v)}" for k, v in values.items()]
    for phase in data.get("phases", []):
        lines += ["", "[[phases]]"] + [f"{k} = {scalar(v)}" for k, v in phase.items()]
    return "\n".join(lines) + "\n"


def schema_markdown() -> str:
    """Every table and key with its default and meaning, as the Markdown of docs/evolution.md."""
    def shown(value: Any) -> str:
        return "`" + to_toml({"v": value}).split(" = ", 1)[1].strip() + "`"

    out = []
    for section, keys in [*SCHEMA.items(), ("[phases]", PHASE_KEYS)]:
        title = "top level" if not section else f"[{section}]"
        out += [f"**{title}**", "", "| key | default | meaning |", "|---|---|---|"]
        for name, key in keys.items():
            doc = key.doc + (f" One of {', '.join(key.choices)}." if key.choices else "")
            out.append(f"| `{name}` | {shown(key.default)} | {doc} |")
        out.append("")
    return "\n".join(out)
