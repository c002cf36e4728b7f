"""Whigham's CFG-GP operators: generation, crossover and mutation driven by a grammar.

- Generation derives a tree from a non-terminal, choosing among the rules that fit
  in the remaining depth with their probabilities renormalised (Whigham 1995).
- Crossover swaps two subtrees rooted at the same non-terminal of the same tree
  (the ``symbol`` every generated node remembers).
- Mutation regenerates a subtree from its non-terminal, each node with the given
  probability (the paper: 0.01 per non-terminal node).

Offspring past the size or depth limit are replaced by their parent. Every random
decision comes from the generator passed in.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from imitgp.errors import ProgramError
from imitgp.program.grammar import Grammar, Rule
from imitgp.program.structures import get_structure
from imitgp.program.tree import Node, Program, replace_at
from imitgp.registry import get

__all__ = ["Limits", "annotate", "annotate_program", "crossover", "generate", "generate_program", "mutate",
           "ramped_program"]


@dataclass(frozen=True)
class Limits:
    """Depth and size bounds of every tree (depth counts primitive nodes)."""

    max_depth: int = 8
    max_size: int = 40


def _choose(rules: list[Rule], rng: np.random.Generator) -> Rule:
    weights = np.array([r.p for r in rules])
    return rules[int(rng.choice(len(rules), p=weights / weights.sum()))]


def generate(grammar: Grammar, rng: np.random.Generator, *, max_depth: int, symbol: str | None = None,
             full: bool = False) -> Node:
    """Derive a random tree from ``symbol`` (default: the start) within ``max_depth``.

    ``full`` (Koza's "full" method under a grammar): where a rule that applies a primitive
    to non-terminals fits in the depth left, only such rules are chosen (with their
    probabilities renormalised), so every branch grows until the depth bound forces a
    terminal. The default ("grow") chooses among every rule that fits.
    """
    symbol = symbol or grammar.start
    fitting = [r for r in grammar.rules[symbol] if grammar.rule_depth(r) <= max_depth]
    if not fitting:
        raise ProgramError(f"{grammar.source}: {symbol} cannot be derived within depth {max_depth} "
                           f"(it needs {grammar.min_depth(symbol)})")
    if full:
        growing = [r for r in fitting if r.args or r.form == "chain"]
        fitting = growing or fitting
    rule = _choose(fitting, rng)
    if rule.form == "chain":
        return generate(grammar, rng, max_depth=max_depth, symbol=rule.name, full=full)
    if rule.form == "class":
        spec = grammar.primitives_of(rule)
        names = [s.name for s, _ in spec]
        weights = np.array([p for _, p in spec])
        op = names[int(rng.choice(len(names), p=weights / weights.sum()))]
    else:
        op = rule.name
    params = get(op).sample_params(rng)
    children = tuple(generate(grammar, rng, max_depth=max_depth - 1, symbol=arg, full=full) for arg in rule.args)
    return Node(op, params, children, symbol)


def generate_program(structure: str, grammars: Mapping[str, Grammar], rng: np.random.Generator, *,
                     limits: Limits = Limits(), depth: int | None = None, full: bool = False) -> Program:
    """A random program of a structure: one tree per grammar, plus go-to-goal parameters.

    ``depth`` (default: the limit's) and ``full`` are for ramped half-and-half
    initialisation (:func:`ramped_program`).
    """
    shape = get_structure(structure)
    trees = {name: _generate_limited(grammars[name], rng, limits, depth, full) for name in shape.trees}
    params = {name: spec.sample(rng) for name, spec in shape.params.items()}
    return Program(structure, trees, params, grammar=grammars["command"].name)


def ramped_program(index: int, structure: str, grammars: Mapping[str, Grammar], rng: np.random.Generator, *,
                   limits: Limits = Limits()) -> Program:
    """Ramped half-and-half under the grammar (Koza 1992): individual ``index`` of a
    population gets a depth bound cycling through 3..max_depth and alternates the full
    and grow methods, for a more varied first population."""
    lowest = min(3, limits.max_depth)
    depths = list(range(lowest, limits.max_depth + 1))
    return generate_program(structure, grammars, rng, limits=limits, depth=depths[(index // 2) % len(depths)],
                            full=index % 2 == 0)


def _generate_limited(grammar: Grammar, rng: np.random.Generator, limits: Limits, depth: int | None = None,
                      full: bool = False) -> Node:
    depth = max(depth or limits.max_depth, grammar.min_depth(grammar.start))
    for attempt in range(100):
        # a full tree too big for the size bound 50 times over: grow instead
        tree = generate(grammar, rng, max_depth=depth, full=full and attempt < 50)
        if tree.size <= limits.max_size:
            return tree
    return tree  # pragma: no cover - the probabilities of Table 2 give small trees


# -- symbols of hand-made programs ---------------------------------------------------------

def annotate(tree: Node, grammar: Grammar, symbol: str | None = None, where: str = "tree") -> Node:
    """Give every node of a hand-made tree the non-terminal it derives from.

    Raises ProgramError when the grammar cannot derive the tree (a seed program
    from another grammar).
    """
    symbol = symbol or grammar.start
    deeper: ProgramError | None = None
    for rule in grammar.rules[symbol]:
        if rule.form == "chain":
            try:
                return annotate(tree, grammar, rule.name, where)
            except ProgramError as error:
                deeper = error
                continue
        ops = [s.name for s, _ in grammar.primitives_of(rule)]
        if tree.op in ops and len(rule.args) == len(tree.children):
            children = tuple(annotate(child, grammar, arg, f"{where}/{tree.op}")
                             for child, arg in zip(tree.children, rule.args))
            return Node(tree.op, tree.params, children, symbol)
    if deeper is not None:
        raise deeper  # the chain got further: its error says more
    raise ProgramError(f"{where}: {tree.op} cannot be derived from {symbol} in grammar {grammar.name}")


def annotate_program(program: Program, grammars: Mapping[str, Grammar]) -> Program:
    trees = {name: annotate(tree, grammars[name], where=name) for name, tree in program.trees.items()}
    return Program(program.structure, trees, program.params, program.grammar or grammars["command"].name,
                   program.camera, program.objectives, program.provenance)


# -- crossover ------------------------------------------------------------------------------

def _points(tree: Node) -> list[tuple[tuple[int, ...], Node]]:
    """(index path, node) of every node that has a symbol."""
    out, stack = [], [((), tree)]
    while stack:
        path, current = stack.pop()
        if current.symbol:
            out.append((path, current))
        stack.extend((path + (i,), c) for i, c in enumerate(current.children))
    return out


def _fits(tree: Node, limits: Limits) -> bool:
    return tree.depth <= limits.max_depth and tree.size <= limits.max_size


def _with_tree(program: Program, name: str, tree: Node) -> Program:
    trees = dict(program.trees)
    trees[name] = tree
    return Program(program.structure, trees, program.params, program.grammar, program.camera)


def crossover(a: Program, b: Program, rng: np.random.Generator, *,
              limits: Limits = Limits()) -> tuple[Program, Program]:
    """Swap two subtrees rooted at the same non-terminal (Whigham); parents when none fit.

    The tree is chosen at random among the structure's trees, the point in ``a``
    uniformly among its nodes whose non-terminal also occurs in ``b``'s tree.
    """
    names = list(a.trees)
    name = names[int(rng.integers(len(names)))]
    points_a, points_b = _points(a.trees[name]), _points(b.trees[name])
    by_symbol: dict[str, list] = {}
    for path, current in points_b:
        by_symbol.setdefault(current.symbol, []).append((path, current))
    shared = [(p, n) for p, n in points_a if n.symbol in by_symbol]
    if not shared:
        return a, b
    path_a, sub_a = shared[int(rng.integers(len(shared)))]
    options = by_symbol[sub_a.symbol]
    path_b, sub_b = options[int(rng.integers(len(options)))]
    tree_a = replace_at(a.trees[name], path_a, sub_b)
    tree_b = replace_at(b.trees[name], path_b, sub_a)
    child_a = _with_tree(a, name, tree_a) if _fits(tree_a, limits) else a
    child_b = _with_tree(b, name, tree_b) if _fits(tree_b, limits) else b
    params_a, params_b = dict(child_a.params), dict(child_b.params)
    own = a.shape.params
    if own and rng.random() < 0.5:  # uniform crossover of the structure's parameters (go-to-goal)
        key = list(own)[int(rng.integers(len(own)))]
        params_a[key], params_b[key] = b.params[key], a.params[key]
        child_a = Program(child_a.structure, child_a.trees, params_a, child_a.grammar, child_a.camera)
        child_b = Program(child_b.structure, child_b.trees, params_b, child_b.grammar, child_b.camera)
    return child_a, child_b


# -- mutation -------------------------------------------------------------------------------

def _mutate_tree(tree: Node, grammar: Grammar, rng: np.random.Generator, rate: float, depth: int,
                 limits: Limits, param_rate: float, param_scale: float) -> Node:
    if tree.symbol and rng.random() < rate:
        room = limits.max_depth - depth + 1
        if grammar.min_depth(tree.symbol) <= room:
            return generate(grammar, rng, max_depth=room, symbol=tree.symbol)
    params = tree.params
    if param_rate > 0 and tree.params and rng.random() < param_rate:
        specs = tree.primitive.params
        params = {name: specs[name].perturb(value, rng, param_scale) for name, value in tree.params.items()}
    children = tuple(_mutate_tree(c, grammar, rng, rate, depth + 1, limits, param_rate, param_scale)
                     for c in tree.children)
    if params is tree.params and all(new is old for new, old in zip(children, tree.children)):
        return tree
    return Node(tree.op, params, children, tree.symbol)


def mutate(program: Program, grammars: Mapping[str, Grammar], rng: np.random.Generator, *,
           rate: float = 0.01, limits: Limits = Limits(), param_rate: float = 0.0,
           param_scale: float = 0.1) -> Program:
    """Regenerate each node's subtree with probability ``rate`` (and each goal parameter).

    Beyond the paper, ``param_rate`` > 0 also moves the parameters of each node with
    that probability by a small step (:meth:`~imitgp.kinds.Param.perturb`,
    ``param_scale``): subtree regeneration alone rarely tunes a constant or a window.
    """
    trees = {}
    for name, tree in program.trees.items():
        new = _mutate_tree(tree, grammars[name], rng, rate, 1, limits, param_rate, param_scale)
        trees[name] = new if _fits(new, limits) else tree
    params = dict(program.params)
    for name, spec in program.shape.params.items():
        if name in params and rng.random() < rate:
            params[name] = spec.sample(rng)
    if all(trees[n] is program.trees[n] for n in trees) and params == dict(program.params):
        return program
    return Program(program.structure, trees, params, program.grammar, program.camera)
