"""The built-in simulated world and the simulator adapter protocol.

``imitgp.sim`` owns everything a closed-loop evaluation needs from a world
(Barate & Manzanera 2009, sec. 4.1) and the expert demonstrations that stand in for
hand-guided driving (sec. 4.2, 6.1):

- ``protocol``: the adapter (``Simulator``: reset(course), step(command, dt)) and its
  records ``Observation``, ``Command``, ``Pose``;
- ``world``: world files (TOML) and their validation; ``worlds/`` holds the built-ins;
- ``raycast`` and ``textures``: the 2.5D renderer; ``geometry`` and ``robot``:
  distances, kinematics and collisions; ``env``: ``SimWorld``, the built-in simulator;
- ``expert`` and ``demos``: the planner that drives like a careful human, and
  ``record_demonstrations`` that writes the standard dataset;
- ``render``: map and camera-view pictures.

Importing this package is cheap: names are loaded from their modules on first use.
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = [
    "CONTACT_DISTANCE_M",
    "Command",
    "Observation",
    "Pose",
    "SimWorld",
    "Simulator",
    "World",
    "load_world",
    "record_demonstrations",
    "world_names",
]

_LAZY = {
    "CONTACT_DISTANCE_M": "imitgp.sim.protocol",
    "Command": "imitgp.sim.protocol",
    "Observation": "imitgp.sim.protocol",
    "Pose": "imitgp.sim.protocol",
    "Simulator": "imitgp.sim.protocol",
    "SimWorld": "imitgp.sim.env",
    "World": "imitgp.sim.world",
    "load_world": "imitgp.sim.world",
    "world_names": "imitgp.sim.world",
    "record_demonstrations": "imitgp.sim.demos",
}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'imitgp.sim' has no attribute {name!r}")
    return getattr(importlib.import_module(module), name)


def __dir__() -> list[str]:
    return sorted(__all__)
