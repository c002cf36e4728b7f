"""Options shared by several commands, declared once (typer ``Annotated`` types)."""

from __future__ import annotations

import enum
from typing import Annotated

import typer


class RotationSource(str, enum.Enum):
    """Where optical flow de-rotation takes the rotation from (imitgp.evaluate.context)."""

    auto = "auto"
    odometry = "odometry"
    visual = "visual"
    none = "none"


Rotation = Annotated[RotationSource, typer.Option(
    help="Rotation to de-rotate optical flow by: auto (odometry when recorded, else visual), odometry, "
         "visual (estimated from the images) or none. Never the recorded commands.")]
ClipSeconds = Annotated[float | None, typer.Option(
    help="Cut the clips into pieces of this length first. Default: as the run that evolved the program did.",
    show_default=False)]
