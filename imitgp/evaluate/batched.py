"""The batched interpreter: a program on a whole clip, node by node.

Every node produces its output for all T frames before its parent runs: images
and flows as lists of T frames (spatial filters run per frame in OpenCV, temporal
ones along time), REAL and BOOL as ``(T,)`` arrays, commands as ``(T, 2)``.
Identical subtrees (same canonical hash) are computed once per clip.

Bad values: every REAL, BOOL and COMMAND output is checked; a non-finite value on
any frame makes the evaluation invalid, and so does an exception raised by a
primitive. Nothing raises out of :func:`run_batched`; an invalid result carries
the node and the reason, and fitness scores it the worst value. Images and flows
are not checked pixel by pixel (it would cost as much as a filter): a NaN or inf
in them reaches the window integral that reads them, whose REAL output is
checked (a threshold maps a NaN pixel to 0, as NaN > level is false).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from imitgp.evaluate._nodes import apply_clip
from imitgp.program.tree import GOAL_MAX_YAW, Node, Program, filtered_image_node, walk
from imitgp.program.types import Kind
from imitgp.vision.registry import FrameContext

__all__ = ["BatchedResult", "SubtreeCache", "goal_command", "run_batched"]


@dataclass
class BatchedResult:
    """What a program did on a clip.

    Attributes
    ----------
    forward, yaw : float64[T]
        The program's commands, cm/s and deg/s (NaN where invalid).
    valid : bool
        False when a node gave a non-finite value or raised.
    error : str or None
        Why not valid: the node's path and the problem.
    outputs : dict of str to value, or None
        With ``keep=True``: every node's output by path (images as lists of frames).
    """

    forward: np.ndarray
    yaw: np.ndarray
    valid: bool = True
    error: str | None = None
    outputs: dict[str, Any] | None = field(default=None, repr=False)


class _Invalid(Exception):
    pass


# Scalar series are small (T floats) and their subtrees hold most of the work: cache them.
_CACHED_KINDS = (Kind.REAL, Kind.BOOL)


class SubtreeCache:
    """Results of REAL and BOOL subtrees by (clip, canonical hash), least recently used out.

    Evolution re-evaluates the same subtrees over and over (crossover moves them
    between individuals); their scalar series are a few hundred bytes per clip, so a
    bounded cache of them avoids most of the image and flow work.
    """

    def __init__(self, max_bytes: int = 64 << 20) -> None:
        from collections import OrderedDict

        self.max_bytes = max_bytes
        self.bytes = 0
        self.hits = self.misses = 0
        self._items: OrderedDict = OrderedDict()

    def __contains__(self, key) -> bool:
        found = key in self._items
        self.hits += found
        self.misses += not found
        return found

    def get(self, key):
        self._items.move_to_end(key)
        return self._items[key]

    def put(self, key, value: np.ndarray) -> None:
        if key in self._items:
            return
        value = np.array(value)  # a private copy: callers must not see it change
        value.setflags(write=False)
        self._items[key] = value
        self.bytes += value.nbytes + 100
        while self.bytes > self.max_bytes and self._items:
            _, old = self._items.popitem(last=False)
            self.bytes -= old.nbytes + 100


def goal_command(program: Program, ctx: FrameContext) -> tuple[np.ndarray, np.ndarray]:
    """The restricted structure's go-to-goal command over the context's frames."""
    direction = np.asarray(ctx.target_direction, np.float64)
    forward = np.full(direction.shape, float(program.params["goal_speed"]))
    yaw = np.clip(program.params["goal_gain"] * direction, -GOAL_MAX_YAW, GOAL_MAX_YAW)
    return forward, yaw


class _ClipEvaluator:
    def __init__(self, ctx: FrameContext, count: int, keep: bool, cache: SubtreeCache | None = None,
                 clip_key: str = "") -> None:
        self.ctx, self.count, self.keep = ctx, count, keep
        self.cache, self.clip_key = (None if keep else cache), clip_key
        self.memo: dict[str, Any] = {}
        self.outputs: dict[str, Any] = {}
        self.filtered: Any = None
        self.filtered_key = ""  # hash of the node that made ``filtered`` (part of cache keys)

    def run(self, root: Node, prefix: str) -> Any:
        paths = {id(n): p for p, n in walk(root, prefix)} if self.keep else {}
        return self._eval(root, paths, f"{prefix}/{root.op}")

    def _eval(self, current: Node, paths: dict, where: str) -> Any:
        key = current.hash
        spec = current.primitive
        cached = spec.returns in _CACHED_KINDS and self.cache is not None
        # A subtree reading the filtered image depends on the detection tree as well.
        cache_key = (self.clip_key, key, self.filtered_key if current.reads_filtered else "")
        if key in self.memo:
            value = self.memo[key]
        elif cached and cache_key in self.cache:
            value = self.memo[key] = self.cache.get(cache_key)
        else:
            inputs = [self._eval(child, paths, f"{where}/{i}_{child.op}")
                      for i, child in enumerate(current.children)]
            try:
                value = apply_clip(spec, dict(current.params), inputs, self.ctx, self.count,
                                   filtered=self.filtered)
            except Exception as error:  # noqa: BLE001 - a failing candidate, not a crash
                raise _Invalid(f"{where}: {type(error).__name__}: {error}") from None
            if spec.returns in (Kind.REAL, Kind.COMMAND) and not np.isfinite(value).all():
                bad = int(np.flatnonzero(~np.isfinite(np.reshape(value, (self.count, -1))).all(axis=1))[0])
                raise _Invalid(f"{where}: non-finite value on frame {bad}")
            self.memo[key] = value
            if cached:
                self.cache.put(cache_key, value)
        if self.keep:
            self.outputs[paths.get(id(current), where)] = value
        return value


def run_batched(program: Program, ctx: FrameContext, *, keep: bool = False,
                cache: SubtreeCache | None = None, clip_key: str = "") -> BatchedResult:
    """Evaluate ``program`` on the clip context ``ctx`` (see :func:`~imitgp.evaluate.clip_context`).

    Parameters
    ----------
    keep : bool
        Return every node's output (for viewers; bypasses the cache).
    cache : SubtreeCache, optional
        Shared results of scalar subtrees, keyed by ``clip_key`` and subtree hash.

    Never raises for a bad program or bad values: see :class:`BatchedResult`.
    """
    count = len(ctx.dt)
    evaluator = _ClipEvaluator(ctx, count, keep, cache, clip_key)
    with np.errstate(all="ignore"):  # overflow and 0/0 become inf/NaN, caught below
        return _run(program, ctx, evaluator, count, keep)


def _run(program: Program, ctx: FrameContext, evaluator: _ClipEvaluator, count: int,
         keep: bool) -> BatchedResult:
    try:
        if program.structure == "restricted":
            detection = program.trees["detection"]
            obstacle = np.asarray(evaluator.run(detection, "detection"), bool)
            source = filtered_image_node(detection)
            if source is not None:  # computed unless the detection's scalar came from the cache
                evaluator.filtered_key = source.hash
                evaluator.filtered = evaluator.memo.get(source.hash)
                if evaluator.filtered is None:
                    evaluator.filtered = evaluator._eval(source, {}, "detection/filtered")
            command = evaluator.run(program.trees["command"], "command")
            goal_forward, goal_yaw = goal_command(program, ctx)
            forward = np.where(obstacle, command[:, 0], goal_forward)
            yaw = np.where(obstacle, command[:, 1], goal_yaw)
        else:
            command = evaluator.run(program.trees["command"], "command")
            forward, yaw = command[:, 0].copy(), command[:, 1].copy()
    except _Invalid as invalid:
        nan = np.full(count, np.nan)
        return BatchedResult(nan, nan.copy(), False, str(invalid), evaluator.outputs if keep else None)
    return BatchedResult(forward, yaw, True, None, evaluator.outputs if keep else None)
