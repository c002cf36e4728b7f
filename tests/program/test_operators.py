"""Whigham's CFG-GP operators: same-non-terminal crossover, subtree mutation, limits, seeds."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from imitgp.errors import ProgramError
from imitgp.program.grammar import load_grammar
from imitgp.program.operators import Limits, annotate_program, crossover, generate_program, mutate
from imitgp.program.tree import Program, node

GRAMMARS = {"command": load_grammar("command")}
REFERENCE = Path(__file__).resolve().parents[2] / "imitgp" / "program" / "controllers" / "reference-flow-balance.json"


def symbols(program):
    return [n.symbol for _, n in program.nodes()]


def test_generated_nodes_remember_their_non_terminal():
    program = generate_program("command", GRAMMARS, np.random.default_rng(0))
    assert symbols(program)[0] == "COMMAND"
    assert set(symbols(program)) <= {"COMMAND", "REAL", "IMAGE", "OPTICAL_FLOW"}


def test_crossover_swaps_subtrees_of_the_same_non_terminal():
    rng = np.random.default_rng(3)
    population = [generate_program("command", GRAMMARS, rng) for _ in range(40)]
    changed = 0
    for a, b in zip(population[::2], population[1::2]):
        c, d = crossover(a, b, rng, limits=Limits(8, 40))
        for child in (c, d):
            Program.from_json(child.to_json())  # still valid and type-correct
            assert child.depth <= 8 and child.size <= 40
        changed += c.hash != a.hash
        # the multiset of nodes is conserved unless a limit made a child its parent again
        if c.hash != a.hash and d.hash != b.hash:
            assert sorted(symbols(a) + symbols(b)) == sorted(symbols(c) + symbols(d))
    assert changed >= 10


def test_crossover_is_deterministic_for_a_seed():
    population = [generate_program("command", GRAMMARS, np.random.default_rng(k)) for k in range(2)]
    first = crossover(*population, np.random.default_rng(9))
    again = crossover(*population, np.random.default_rng(9))
    assert [p.hash for p in first] == [p.hash for p in again]


def test_mutation_rate_and_limits():
    rng = np.random.default_rng(4)
    program = generate_program("command", GRAMMARS, rng)
    assert mutate(program, GRAMMARS, rng, rate=0.0) is program
    mutated = [mutate(program, GRAMMARS, rng, rate=1.0, limits=Limits(6, 25)) for _ in range(20)]
    assert any(m.hash != program.hash for m in mutated)
    assert all(m.depth <= max(6, program.depth) for m in mutated)


def test_parameter_mutation_moves_parameters_within_range():
    tree = node("directMove", node("scalarConstant", value=30.0),
                node("windowsIntegralCompute", node("gaussian", node("videoImage"), sigma=19.9),
                     alpha0=0.0, windows=Program.load(REFERENCE).trees["command"].children[1]
                     .children[0].params["windows"]))
    program = annotate_program(Program("command", {"command": tree}), GRAMMARS)
    moved = mutate(program, GRAMMARS, np.random.default_rng(5), rate=0.0, param_rate=1.0)
    assert moved.hash != program.hash
    assert [n.op for _, n in moved.nodes()] == [n.op for _, n in program.nodes()]
    Program.from_json(moved.to_json())  # every parameter still in range (sigma <= 20)


def test_seeds_get_their_symbols_or_are_refused():
    seed = annotate_program(Program.load(REFERENCE), GRAMMARS)
    assert symbols(seed) == ["COMMAND", "REAL", "REAL", "REAL", "IMAGE", "OPTICAL_FLOW", "IMAGE", "IMAGE"]
    foreign = Program("command", {"command": node("directMove", node("targetDistance"), node("targetDirection"))})
    with pytest.raises(ProgramError, match="command/directMove: targetDistance cannot be derived from REAL in grammar command"):
        annotate_program(foreign, GRAMMARS)
