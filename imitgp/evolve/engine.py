"""The island NSGA-II engine: populations, breeding, survival and migration.

State is explicit (:class:`EvolutionState`); the engine never evaluates: ``breed``
gives the offspring, the caller evaluates those that are new (an archive by
program hash remembers every evaluation, so unchanged individuals are never
evaluated twice), and ``survive`` keeps the best of parents and offspring
(elitist mu + lambda, Deb 2002). Migration: every K generations each island sends
k migrants chosen by binary tournament to the next island of the ring, where
they replace the k worst individuals (last by the crowded comparison).

Randomness: generation g of island i draws from ``default_rng([seed, g, i])``
(migration from ``[seed, g, islands]``), so a run resumed from a checkpoint, or
run on another executor, makes exactly the same decisions.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from imitgp.evolve import nsga2
from imitgp.program.grammar import Grammar
from imitgp.program.operators import Limits, crossover, generate_program, mutate, ramped_program
from imitgp.program.tree import Program

__all__ = [
    "EvolutionConfig",
    "EvolutionState",
    "Island",
    "breed",
    "front_of",
    "initial_population",
    "inject",
    "migrate",
    "objective_vector",
    "survive",
]


@dataclass(frozen=True)
class EvolutionConfig:
    """The parameters of the evolution (the recipe's ``[evolution]`` and ``[objectives]``)."""

    structure: str
    islands: int = 4
    population: int = 100
    crossover: float = 0.8
    mutation: float = 0.01
    migration_interval: int = 10
    migrants: int = 5
    seed: int = 1
    size_objective: bool = False
    limits: Limits = Limits()
    param_mutation: float = 0.0  # beyond the paper: per-node probability of a parameter step
    param_scale: float = 0.1
    init: str = "grow"  # "grow" (the paper's generation) or "ramped" (ramped half-and-half)


@dataclass
class Island:
    """One island: its programs and their objectives ``float[M, k]``."""

    programs: list[Program]
    objectives: np.ndarray


@dataclass
class EvolutionState:
    """Everything the evolution carries from one generation to the next.

    The archive holds the current phase's objectives (a phase scores programs by
    other objectives: it starts its own archive); ``evaluations`` counts them all.
    """

    generation: int
    islands: list[Island]
    archive: dict[str, list[float]] = field(default_factory=dict)  # program hash -> objectives
    best_validation: float = float("inf")
    stale: int = 0  # generations without a better validation score
    phase: int = 0
    evaluations: int = 0


def objective_vector(objectives: Mapping[str, float], names: Sequence[str], size: int,
                     config: EvolutionConfig) -> list[float]:
    """The minimised objectives of a score, in ``names``' order (NaN for a failed one), and the
    size when it is an objective."""
    values = [float(objectives[name]) for name in names]
    return values + [float(size)] if config.size_objective else values


def _rng(config: EvolutionConfig, generation: int, island: int) -> np.random.Generator:
    return np.random.default_rng([config.seed, generation, island])


def initial_population(config: EvolutionConfig, grammars: Mapping[str, Grammar],
                       seeds: Sequence[Program] = ()) -> list[list[Program]]:
    """Random programs for every island; seed programs go round-robin onto the islands."""
    islands = []
    for i in range(config.islands):
        rng = _rng(config, 0, i)
        mine = [s for k, s in enumerate(seeds) if k % config.islands == i][: config.population]
        if config.init == "ramped":
            randoms = [ramped_program(k, config.structure, grammars, rng, limits=config.limits)
                       for k in range(config.population - len(mine))]
        else:
            randoms = [generate_program(config.structure, grammars, rng, limits=config.limits)
                       for _ in range(config.population - len(mine))]
        islands.append(mine + randoms)
    return islands


def breed(state: EvolutionState, config: EvolutionConfig, grammars: Mapping[str, Grammar]) -> list[list[Program]]:
    """Offspring of every island for generation ``state.generation + 1``."""
    generation = state.generation + 1
    offspring = []
    for i, island in enumerate(state.islands):
        rng = _rng(config, generation, i)
        ranks = nsga2.non_dominated_sort(island.objectives)
        crowding = nsga2.crowding_distance(island.objectives, ranks)
        parents = nsga2.binary_tournament(ranks, crowding, k=config.population + config.population % 2, rng=rng)
        children: list[Program] = []
        for a, b in zip(parents[0::2], parents[1::2]):
            pa, pb = island.programs[a], island.programs[b]
            if rng.random() < config.crossover:
                pa, pb = crossover(pa, pb, rng, limits=config.limits)
            for child in (pa, pb):
                children.append(mutate(child, grammars, rng, rate=config.mutation, limits=config.limits,
                                       param_rate=config.param_mutation, param_scale=config.param_scale))
        offspring.append(children[: config.population])
    return offspring


def survive(state: EvolutionState, offspring: list[list[Program]], config: EvolutionConfig) -> None:
    """Elitist (mu + lambda) survival on every island; offspring must be in the archive."""
    for island, children in zip(state.islands, offspring):
        programs = island.programs + children
        objectives = np.vstack([island.objectives, [state.archive[c.hash] for c in children]])
        keep = nsga2.survive(objectives, mu=config.population)
        island.programs = [programs[k] for k in keep]
        island.objectives = objectives[keep]
    state.generation += 1


def migrate(state: EvolutionState, config: EvolutionConfig) -> bool:
    """Ring migration when the generation is due; True if it happened."""
    if config.islands < 2 or config.migrants == 0 or state.generation % config.migration_interval:
        return False
    rng = _rng(config, state.generation, config.islands)
    chosen = []
    for island in state.islands:
        ranks = nsga2.non_dominated_sort(island.objectives)
        crowding = nsga2.crowding_distance(island.objectives, ranks)
        picks = nsga2.binary_tournament(ranks, crowding, k=config.migrants, rng=rng)
        chosen.append(([island.programs[k] for k in picks], island.objectives[picks].copy()))
    for i, island in enumerate(state.islands):
        programs, objectives = chosen[i - 1]  # from the previous island of the ring
        for slot, program, values in zip(_worst_slots(island, config.migrants), programs, objectives):
            island.programs[slot] = program
            island.objectives[slot] = values
    return True


def inject(state: EvolutionState, seeds: Sequence[Program]) -> None:
    """Put ``seeds`` into the islands, round-robin as in the first population, each in place
    of the worst individual left on its island (last by the crowded comparison of the
    objectives the island holds). The caller evaluates them (a phase change does)."""
    islands = len(state.islands)
    for i, island in enumerate(state.islands):
        mine = [s for k, s in enumerate(seeds) if k % islands == i][: len(island.programs)]
        if not mine:
            continue
        for slot, seed in zip(reversed(_worst_slots(island, len(mine))), mine):  # the worst first
            island.programs[slot] = seed


def _worst_slots(island: Island, n: int) -> list[int]:
    """The slots of the island's ``n`` worst individuals by the crowded comparison, best of them first."""
    order = list(nsga2.survive(island.objectives, mu=len(island.programs)))  # best first
    return order[len(order) - n:]


def front_of(state: EvolutionState) -> list[tuple[Program, np.ndarray]]:
    """The non-dominated programs over all islands (unique by hash)."""
    seen: dict[str, tuple[Program, np.ndarray]] = {}
    for island in state.islands:
        for program, values in zip(island.programs, island.objectives):
            seen.setdefault(program.hash, (program, values))
    items = list(seen.values())
    objectives = np.vstack([v for _, v in items])
    ranks = nsga2.non_dominated_sort(objectives)
    return [items[k] for k in np.flatnonzero(ranks == 0) if np.isfinite(objectives[k]).all()]
