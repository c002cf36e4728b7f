"""The vision primitives of Barate & Manzanera 2009 (sec. 3.2, Table 1) and their registry.

Spatial and temporal filters, optical flow and its projections, window integrals,
scalar operators and terminals: each one decorated function registered in
:data:`imitgp.vision.registry.REGISTRY` (see :mod:`imitgp.vision.registry`).
"""

from imitgp.vision.registry import REGISTRY, FrameContext, Primitive, get, primitive

__all__ = ["REGISTRY", "FrameContext", "Primitive", "all_primitives", "get", "primitive"]


def all_primitives() -> dict[str, Primitive]:
    """Every registered primitive by name (the built-in ones loaded)."""
    get("videoImage")
    return REGISTRY
