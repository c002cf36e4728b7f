"""The island engine's decisions: breeding, (mu + lambda) survival, ring migration."""

from __future__ import annotations

import numpy as np
import pytest

from imitgp.evolve import engine
from imitgp.program.grammar import load_grammar
from imitgp.program.operators import Limits, generate_program

GRAMMARS = {"command": load_grammar("command")}


def _programs(count: int, seed: int) -> list:
    rng = np.random.default_rng(seed)
    out, seen = [], set()
    while len(out) < count:
        program = generate_program("command", GRAMMARS, rng, limits=Limits(6, 20))
        if program.hash not in seen:
            seen.add(program.hash)
            out.append(program)
    return out


def _state(islands: int, population: int, *, generation: int = 0) -> engine.EvolutionState:
    """Islands whose single objective is 100 x island + position: island 0 holds 0..M-1."""
    state = engine.EvolutionState(generation, [])
    programs = _programs(islands * population, seed=5)
    for i in range(islands):
        mine = programs[i * population:(i + 1) * population]
        values = np.array([[100.0 * i + k] for k in range(population)])
        state.islands.append(engine.Island(mine, values))
        for program, value in zip(mine, values):
            state.archive[program.hash] = list(value)
    return state


def test_migration_goes_round_the_ring_and_replaces_the_worst():
    config = engine.EvolutionConfig(structure="command", islands=3, population=6, migrants=2,
                                    migration_interval=5, seed=1)
    state = _state(3, 6, generation=5)
    before = [list(island.programs) for island in state.islands]
    assert engine.migrate(state, config)
    for i, island in enumerate(state.islands):
        source = {p.hash for p in before[i - 1]}  # island 0 receives from island 2: the ring
        arrived = [k for k, p in enumerate(island.programs) if p.hash in source]
        assert sorted(arrived) == [4, 5]  # the two worst slots (objectives 4 and 5 of the island)
        # a migrant keeps its objectives; the others stay where they were
        for k in arrived:
            assert island.objectives[k, 0] // 100 == (i - 1) % 3
        assert island.programs[:4] == before[i][:4]


def test_migration_waits_for_its_interval_and_needs_two_islands():
    config = engine.EvolutionConfig(structure="command", islands=3, population=6, migrants=2, migration_interval=5)
    state = _state(3, 6, generation=4)
    before = [list(island.programs) for island in state.islands]
    assert not engine.migrate(state, config)
    assert [island.programs for island in state.islands] == before
    alone = engine.EvolutionConfig(structure="command", islands=1, population=6, migrants=2, migration_interval=1)
    assert not engine.migrate(_state(1, 6, generation=5), alone)


def test_seeds_injected_at_a_phase_change_replace_the_worst_round_robin():
    state = _state(2, 6)
    before = [list(island.programs) for island in state.islands]
    seeds = _programs(15, seed=11)[12:]
    engine.inject(state, seeds)
    # seeds 0 and 2 onto island 0, seed 1 onto island 1, each in place of the worst left there
    assert state.islands[0].programs[5] is seeds[0] and state.islands[0].programs[4] is seeds[2]
    assert state.islands[1].programs[5] is seeds[1]
    assert state.islands[0].programs[:4] == before[0][:4] and state.islands[1].programs[:5] == before[1][:5]
    engine.inject(state, [])
    assert state.islands[1].programs[5] is seeds[1]


def test_survival_keeps_the_best_of_parents_and_offspring():
    config = engine.EvolutionConfig(structure="command", islands=1, population=6)
    state = _state(1, 6)
    parents = list(state.islands[0].programs)
    offspring = _programs(12, seed=9)[6:]
    for k, child in enumerate(offspring):  # children 0, 2, 4 beat every parent; 1, 3, 5 lose to all
        state.archive[child.hash] = [-10.0 + k] if k % 2 == 0 else [50.0 + k]
    engine.survive(state, [offspring], config)
    kept = state.islands[0]
    assert state.generation == 1
    assert {p.hash for p in kept.programs} == {offspring[0].hash, offspring[2].hash, offspring[4].hash,
                                               parents[0].hash, parents[1].hash, parents[2].hash}
    assert sorted(kept.objectives[:, 0]) == [-10.0, -8.0, -6.0, 0.0, 1.0, 2.0]


def test_breeding_is_seeded_per_island_and_generation():
    config = engine.EvolutionConfig(structure="command", islands=2, population=6, crossover=0.0, mutation=0.0, seed=3)
    state = _state(2, 6)
    first = engine.breed(state, config, GRAMMARS)
    again = engine.breed(state, config, GRAMMARS)
    assert [[p.hash for p in children] for children in first] == [[p.hash for p in children] for children in again]
    assert [len(children) for children in first] == [6, 6]
    # no crossover, no mutation: the children are the parents the tournaments chose
    for island, children in zip(state.islands, first):
        assert {c.hash for c in children} <= {p.hash for p in island.programs}
    # island 0's offspring does not depend on island 1
    state.islands[1].objectives = state.islands[1].objectives[::-1].copy()
    changed = engine.breed(state, config, GRAMMARS)
    assert [p.hash for p in changed[0]] == [p.hash for p in first[0]]
    # the next generation draws otherwise
    state.generation = 1
    later = engine.breed(state, config, GRAMMARS)
    assert [p.hash for p in later[0]] != [p.hash for p in first[0]]


def test_binary_tournaments_favour_the_better_ranks():
    config = engine.EvolutionConfig(structure="command", islands=1, population=20, crossover=0.0, mutation=0.0,
                                    seed=4)
    state = _state(1, 20)
    rank = {p.hash: k for k, p in enumerate(state.islands[0].programs)}
    chosen = [rank[c.hash] for generation in range(10) for c in engine.breed(
        engine.EvolutionState(generation, state.islands, state.archive), config, GRAMMARS)[0]]
    # a tournament of two: the better half is chosen about three times as often as the worse
    better = sum(k < 10 for k in chosen)
    assert better / len(chosen) == pytest.approx(0.75, abs=0.08)


def test_best_json_is_chosen_on_validation_scores_and_a_failure_there_comes_last():
    import math

    from imitgp.evolve.run import _select
    from imitgp.program.grammar import load_grammar
    from imitgp.program.operators import Limits, generate_program

    grammar = load_grammar("command")
    rng = np.random.default_rng(5)
    programs = []
    while len(programs) < 3:
        p = generate_program("command", {"command": grammar}, rng, limits=Limits(5, 12))
        if p.hash not in {q.hash for q in programs}:
            programs.append(p)
    front = [(programs[0], np.array([1.0, 10.0])), (programs[1], np.array([1.0, 12.0])),
             (programs[2], np.array([1.0, 11.0]))]
    by_y = lambda v: float(v[1])  # noqa: E731
    assert _select(front, by_y)[0] is programs[0]  # on training scores
    validation = {programs[0].hash: [1.0, 30.0, 0.1], programs[1].hash: [1.0, 20.0, 0.1],
                  programs[2].hash: [1.0, math.nan, 0.1]}
    assert _select(front, by_y, validation, 2)[0] is programs[1]  # lowest validation Y
    validation[programs[1].hash] = [1.0, math.nan, 0.1]
    assert _select(front, by_y, validation, 2)[0] is programs[0]  # failures last
