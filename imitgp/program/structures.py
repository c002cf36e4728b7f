"""The controller structures (DESIGN.md "Programs", paper sec. 3.3), each described once.

A :class:`Structure` says which trees a program has and what each root gives, which
shipped grammar derives each tree by default, the structure's own parameters, and how
its trees' outputs combine into the command. Programs, generation, the GP operators,
both interpreters, recipes and viewers read these descriptions; none branches on a
structure's name.

``command``
    one tree, root ``directMove`` on the video (sec. 6);
``free``
    one tree that may also read the target's distance and direction (sec. 3.3);
``restricted``
    a ``detection`` tree (BOOL) and a ``command`` tree that may read the detection
    tree's filtered image; when no obstacle is detected the robot goes to the target
    at an evolved speed with a proportional turn (sec. 3.3, Fig. 2).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

from imitgp.errors import ProgramError
from imitgp.kinds import Kind, Param, Uniform

__all__ = ["GOAL_MAX_YAW", "GOAL_PARAMS", "OUTPUTS", "STRUCTURES", "Structure", "get_structure"]

# The two command outputs, in the order of directMove's inputs.
OUTPUTS = ("forward", "yaw")

# The restricted structure's go-to-goal behaviour (no obstacle): forward speed and a
# proportional turn toward the target, yaw = gain * direction, bounded.
GOAL_PARAMS: Mapping[str, Param] = MappingProxyType({
    "goal_speed": Uniform(0.0, 60.0, unit="cm/s"),
    "goal_gain": Uniform(0.0, 3.0, unit="(deg/s)/deg"),
})
GOAL_MAX_YAW = 90.0  # deg/s


@dataclass(frozen=True)
class Structure:
    """One controller structure.

    Attributes
    ----------
    name : str
        The name in programs (``"structure"``) and recipes (``[structure] kind``).
    trees : mapping of str to Kind
        Its trees and the kind each root gives, in evaluation order (the switch first).
    grammars : mapping of str to str
        The shipped grammar that derives each tree by default.
    params : mapping of str to Param
        The structure's own evolved parameters (the restricted go-to-goal speed and gain).
    switch : str or None
        The BOOL tree that chooses, frame by frame, between the command tree (True: an
        obstacle) and going to the target (False). None: the command tree always drives.
    filtered_reader : str or None
        The tree that may read the switch tree's filtered image (``previouslyFilteredImage``).
    summary : str
        One line for help texts.
    """

    name: str
    trees: Mapping[str, Kind]
    grammars: Mapping[str, str]
    params: Mapping[str, Param] = field(default_factory=dict)
    switch: str | None = None
    filtered_reader: str | None = None
    summary: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "trees", MappingProxyType(dict(self.trees)))
        object.__setattr__(self, "grammars", MappingProxyType(dict(self.grammars)))
        object.__setattr__(self, "params", MappingProxyType(dict(self.params)))

    def may_read_filtered(self, tree: str) -> bool:
        """Whether ``tree`` may read the switch tree's filtered image."""
        return tree == self.filtered_reader


STRUCTURES: Mapping[str, Structure] = MappingProxyType({s.name: s for s in (
    Structure("command", {"command": Kind.COMMAND}, {"command": "command"},
              summary="one tree, directMove on the video (sec. 6)"),
    Structure("free", {"command": Kind.COMMAND}, {"command": "free"},
              summary="one tree that may also read the target's distance and direction (sec. 3.3)"),
    Structure("restricted", {"detection": Kind.BOOL, "command": Kind.COMMAND},
              {"detection": "restricted-detection", "command": "restricted-command"},
              params=GOAL_PARAMS, switch="detection", filtered_reader="command",
              summary="an obstacle detection tree; no obstacle: straight to the target (sec. 3.3, Fig. 2)"),
)})


def get_structure(name: str) -> Structure:
    """The structure called ``name``; ProgramError listing the known ones otherwise."""
    try:
        return STRUCTURES[name]
    except (KeyError, TypeError):
        raise ProgramError(f"unknown structure {name!r} (use one of {', '.join(STRUCTURES)})") from None
