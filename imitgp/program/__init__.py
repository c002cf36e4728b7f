"""Programs as data: controller structures, typed trees and their JSON, grammars, GP operators.

A program is a tree of primitive calls (:class:`~imitgp.program.tree.Node`) grouped
into a controller structure (:mod:`~imitgp.program.structures`,
:class:`~imitgp.program.tree.Program`). Grammars, generation and the genetic
operators build on these. Importing this package registers the built-in primitives
(:mod:`imitgp.vision`), so that every program can be read.
"""

import imitgp.vision  # noqa: F401  (registers the built-in primitives)
from imitgp.program.structures import STRUCTURES, Structure, get_structure
from imitgp.program.tree import Node, Program, node

__all__ = ["STRUCTURES", "Node", "Program", "Structure", "get_structure", "node"]
