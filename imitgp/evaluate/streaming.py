"""The streaming interpreter: a controller stepping frame by frame with state.

``Controller.step(image, dt, rotation=None, target=None) -> (forward, yaw)`` is what
the simulator and a robot call. Each node keeps its own state (the previous input
of a two-frame filter, a recursive mean, the last N values), keyed like the
batched interpreter's results, so both give the same commands on the same clip.
The command tree's output is scaled, switched and bounded as the batched
interpreter does (:func:`~imitgp.evaluate.batched.compose`).

Rotation for flow de-rotation: the value passed in (odometry, or the simulator's
true rotation); when None, the controller's ``rotation`` source decides: ``visual``
(the default) estimates it from the previous and the current image
(:func:`imitgp.vision.rotation.estimate_yaw`, as fitness does on a clip without
odometry), ``none`` uses 0. Never the controller's own or a recorded command. A
step on which any scalar node is not finite (as the batched interpreter judges a
clip), or whose evaluation raises, returns the safe command (0, 0), bounded, and
counts a fault.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from imitgp.data.camera import Camera
from imitgp.evaluate._nodes import apply_step
from imitgp.evaluate.batched import compose, goal_command
from imitgp.program.tree import Node, Program, filtered_image_node, walk
from imitgp.kinds import Kind
from imitgp.registry import FrameContext
from imitgp.vision.rotation import estimate_yaw

__all__ = ["Controller"]

_CHECKED = (Kind.REAL, Kind.COMMAND)
LIVE_ROTATION_SOURCES = ("visual", "none")


class Controller:
    """Run a program live.

    Parameters
    ----------
    program : Program
    camera : Camera
        Intrinsics of the images that will be passed to :meth:`step` (rescaled if
        an image of another size comes).
    keep : bool
        Keep every node's output of the last step in :attr:`outputs` (for viewers).
    rotation : {'visual', 'none'}
        Where the rotation comes from on a step given none (see the module docstring).

    Attributes
    ----------
    faults : int
        Steps that gave a non-finite command or raised (their command was (0, 0)).
    last_error : str or None
        The most recent fault.
    """

    def __init__(self, program: Program, camera: Camera, *, keep: bool = False,
                 rotation: str = "visual") -> None:
        if rotation not in LIVE_ROTATION_SOURCES:
            raise ValueError(f"rotation must be one of {', '.join(LIVE_ROTATION_SOURCES)}, got {rotation!r} "
                             "(odometry is passed to step())")
        self.program = program
        self.camera = camera
        self.keep = keep
        self.rotation = rotation
        self.reset()

    def reset(self) -> None:
        """Forget all node state (a new clip or course)."""
        self._state: dict[str, Any] = {}
        self._previous: np.ndarray | None = None
        self.faults = 0
        self.last_error: str | None = None
        self.outputs: dict[str, Any] = {}

    def step(self, image: np.ndarray, dt: float = 0.1, rotation: float | None = None,
             target: tuple[float, float] | None = None) -> tuple[float, float]:
        """One frame in, one command out: (forward cm/s, yaw deg/s, left positive).

        Parameters
        ----------
        image : uint8 or float32 [H, W]
            The gray camera image.
        dt : float
            Seconds since the previous frame.
        rotation : float, optional
            Heading change since the previous frame, rad, left positive (odometry).
        target : (distance cm, direction deg), optional
            The target, for programs that read it (0, 0 when not given).
        """
        frame = np.asarray(image, np.float32)
        camera = self.camera
        if (camera.width, camera.height) != (frame.shape[1], frame.shape[0]):
            camera = camera.resized(frame.shape[1], frame.shape[0])
        first = self._previous is None
        if first:
            rotation = 0.0  # nothing to de-rotate against on the first frame
        elif rotation is None:
            rotation = estimate_yaw(self._previous, frame, k=camera.k) if self.rotation == "visual" else 0.0
        self._previous = frame
        distance, direction = target if target is not None else (0.0, 0.0)
        ctx = FrameContext(frame, float(dt), float(rotation), float(distance), float(direction),
                           camera.k, None, (camera.width, camera.height))
        try:
            with np.errstate(all="ignore"):
                forward, yaw = self._evaluate(ctx)
        except Exception as error:  # noqa: BLE001 - a robot must get a command
            forward, yaw = math.nan, math.nan
            self.last_error = f"{type(error).__name__}: {error}"
        if not (math.isfinite(forward) and math.isfinite(yaw)):
            self.faults += 1
            self.last_error = self.last_error or "non-finite command"
            forward, yaw = (float(v) for v in self.program.bound(0.0, 0.0))
        return forward, yaw

    def _evaluate(self, ctx: FrameContext) -> tuple[float, float]:
        memo: dict[str, Any] = {}
        self.outputs = {}
        program = self.program
        obstacle = None
        switch = program.shape.switch
        if switch:
            detection = program.trees[switch]
            obstacle = bool(self._eval(detection, ctx, memo, switch))
            source = filtered_image_node(detection)
            if source is not None:
                ctx = FrameContext(ctx.image, ctx.dt, ctx.rotation, ctx.target_distance,
                                   ctx.target_direction, ctx.camera_k, memo[source.hash], ctx.size)
        command = np.asarray(self._eval(program.trees["command"], ctx, memo, "command"), np.float64)
        goal = goal_command(program, ctx) if obstacle is not None else None
        forward, yaw = compose(program, command, obstacle, goal)
        return float(forward), float(yaw)

    def _eval(self, root: Node, ctx: FrameContext, memo: dict, prefix: str) -> Any:
        paths = {id(n): p for p, n in walk(root, prefix)} if self.keep else None
        return self._node(root, ctx, memo, paths)

    def _node(self, current: Node, ctx: FrameContext, memo: dict, paths: dict | None) -> Any:
        key = current.hash
        if key not in memo:
            inputs = [self._node(child, ctx, memo, paths) for child in current.children]
            spec = current.primitive
            value = apply_step(spec, dict(current.params), inputs, ctx, self._state, key)
            if spec.returns in _CHECKED and not np.isfinite(value).all():
                # as the batched interpreter: a non-finite scalar anywhere is a fault
                raise ArithmeticError(f"{current.op}: non-finite value")
            memo[key] = value
        if paths is not None:
            self.outputs[paths[id(current)]] = memo[key]
        return memo[key]
