"""Type-directed random trees straight from the registry (no grammar).

For tests and benchmarks that need arbitrary valid programs: every primitive of
the asked type is equally likely, terminals once the depth bound is reached.
Grammar-guided generation (Whigham's CFG-GP, with Table 2's probabilities) is in
the grammar module; this one knows only types.
"""

from __future__ import annotations

import numpy as np

from imitgp.kinds import Kind
from imitgp.program.tree import Node, Program
from imitgp.registry import Primitive, primitives

__all__ = ["random_program", "random_tree"]



def _candidates(kind: Kind, *, terminal: bool, extensions: bool, exclude: set[str]) -> list[Primitive]:
    # not the detection tree's filtered image: the command structure has no detection tree
    return [p for p in primitives().values()
            if p.returns is kind and p.name not in exclude and (extensions or not p.extension)
            and not p.reads_filtered and (not terminal or not p.inputs)]


def random_tree(kind: Kind, rng: np.random.Generator, *, max_depth: int = 5, extensions: bool = False,
                exclude: set[str] | None = None) -> Node:
    """A random valid tree returning ``kind`` of depth at most ``max_depth``.

    Types without terminals (FLOW, BOOL, COMMAND) keep growing past the bound by
    their shortest route to a terminal.
    """
    exclude = exclude or set()
    options = _candidates(kind, terminal=max_depth <= 1, extensions=extensions, exclude=exclude)
    if not options:
        options = _candidates(kind, terminal=False, extensions=extensions, exclude=exclude)
        fewest = min(len(p.inputs) for p in options)  # the shortest way on to a terminal
        options = [p for p in options if len(p.inputs) == fewest]
    spec = options[int(rng.integers(len(options)))]
    children = tuple(random_tree(k, rng, max_depth=max_depth - 1, extensions=extensions, exclude=exclude)
                     for k in spec.inputs)
    return Node(spec.name, spec.sample_params(rng), children)


def random_program(rng: np.random.Generator, *, max_depth: int = 6, extensions: bool = False) -> Program:
    """A random ``command``-structure program."""
    return Program("command", {"command": random_tree(Kind.COMMAND, rng, max_depth=max_depth,
                                                      extensions=extensions)})
