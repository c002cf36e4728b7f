"""Programs as data: value types, parameter distributions, typed trees and their JSON.

A program is a tree of primitive calls (:class:`~imitgp.program.tree.Node`) grouped
into a controller structure (:class:`~imitgp.program.tree.Program`). Grammars,
generation and the genetic operators build on these.
"""

from imitgp.program.types import Choice, Kind, Normal, Param, Uniform, WindowPairs

__all__ = ["Choice", "Kind", "Normal", "Param", "Uniform", "WindowPairs"]
