"""The vision primitives of Barate & Manzanera 2009 (sec. 3.2, Table 1).

Spatial and temporal filters, optical flow and its projections, window integrals,
scalar operators and terminals: each one decorated function, registered in
:mod:`imitgp.registry` when this package is imported (importing :mod:`imitgp.program`
does it for every user of programs). Depends on the kinds and the registry only.
"""

from imitgp.vision import integral, motion, scalar, spatial, temporal  # noqa: F401  (registers them)
