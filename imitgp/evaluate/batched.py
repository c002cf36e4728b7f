"""The batched interpreter: a program on a whole clip, node by node.

Every node produces its output for all T frames before its parent runs: images
and flows as lists of T frames (spatial filters run per frame in OpenCV, temporal
ones along time), REAL and BOOL as ``(T,)`` arrays, commands as ``(T, 2)``.
Identical subtrees (same canonical hash) are computed once per clip. A primitive
linear in its coefficients (:class:`~imitgp.vision.registry.Linear`, the window
integral) is computed from its features, ``(T, n)``, which are kept by the
subtree cache whatever the coefficients, and handed to least-squares fitting.

The command tree's output is then scaled (the program's ``scaling``), switched
with the go-to-goal command where the restricted structure sees no obstacle, and
clipped to the program's ``limits``: :func:`compose`, which the streaming
interpreter applies the same way frame by frame.

Bad values: every REAL, BOOL and COMMAND output is checked; a non-finite value on
any frame makes the evaluation invalid, and so does an exception raised by a
primitive. Nothing raises out of :func:`run_batched`; an invalid result carries
the node and the reason, and fitness scores it the worst value. Images and flows
are not checked pixel by pixel (it would cost as much as a filter): a NaN or inf
in them reaches the window integral that reads them, whose REAL output is
checked (a threshold maps a NaN pixel to 0, as NaN > level is false).
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from imitgp.evaluate._nodes import apply_clip
from imitgp.program.tree import GOAL_MAX_YAW, Node, Program, filtered_image_node, walk
from imitgp.program.types import Kind
from imitgp.vision.registry import FrameContext, Linear

__all__ = ["BatchedResult", "SubtreeCache", "compose", "goal_command", "run_batched"]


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
    command : float64[T, 2] or None
        The command tree's output before scaling and limits.
    uses_command : bool[T] or None
        Where the command tree's output is the command (everywhere but where the
        restricted structure sees no obstacle).
    features : dict of str to float64[T, n]
        The features of every linear node (by node hash) this run computed or read.
    """

    forward: np.ndarray
    yaw: np.ndarray
    valid: bool = True
    error: str | None = None
    outputs: dict[str, Any] | None = field(default=None, repr=False)
    command: np.ndarray | None = field(default=None, repr=False)
    uses_command: np.ndarray | None = field(default=None, repr=False)
    features: dict[str, np.ndarray] = field(default_factory=dict, repr=False)


class _Invalid(Exception):
    pass


# Scalar series are small (T floats) and their subtrees hold most of the work: cache them.
_CACHED_KINDS = (Kind.REAL, Kind.BOOL)


class SubtreeCache:
    """Results of REAL and BOOL subtrees and linear nodes' features, by clip and canonical
    hash, least recently used out.

    Evolution re-evaluates the same subtrees over and over (crossover moves them
    between individuals); their scalar series are a few hundred bytes per clip, so a
    bounded cache of them avoids most of the image and flow work.
    """

    def __init__(self, max_bytes: int = 64 << 20) -> None:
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


def compose(program: Program, command: np.ndarray, uses_command: np.ndarray | None,
            ctx: FrameContext) -> tuple[np.ndarray, np.ndarray]:
    """The commands from the command tree's raw output: scaled, switched, bounded.

    ``command`` is ``[..., 2]`` (one frame or a clip); ``uses_command`` is where the
    restricted structure saw an obstacle (None for the other structures).
    """
    forward, yaw = program.scale(command[..., 0], command[..., 1])
    if uses_command is not None:
        goal_forward, goal_yaw = goal_command(program, ctx)
        forward, yaw = np.where(uses_command, forward, goal_forward), np.where(uses_command, yaw, goal_yaw)
    return program.bound(np.asarray(forward, np.float64), np.asarray(yaw, np.float64))


class _ClipEvaluator:
    def __init__(self, ctx: FrameContext, count: int, keep: bool, cache: SubtreeCache | None = None,
                 clip_key: str = "", local: dict | None = None) -> None:
        self.ctx, self.count, self.keep = ctx, count, keep
        self.cache, self.clip_key = (None if keep else cache), clip_key
        self.local = local  # this evaluation's scalar results by cache key, kept between its runs
        self.memo: dict[str, Any] = {}
        self.outputs: dict[str, Any] = {}
        self.features: dict[str, np.ndarray] = {}
        self.filtered: Any = None
        self.filtered_key = ""  # hash of the node that made ``filtered`` (part of cache keys)

    def run(self, root: Node, prefix: str) -> Any:
        paths = {id(n): p for p, n in walk(root, prefix)} if self.keep else {}
        return self._eval(root, paths, f"{prefix}/{root.op}")

    def _lookup(self, key):
        if self.local is not None and key in self.local:
            return self.local[key]
        if self.cache is not None and key in self.cache:
            value = self.cache.get(key)
            if self.local is not None:
                self.local[key] = value
            return value
        return None

    def _store(self, key, value) -> None:
        if self.local is not None:
            self.local[key] = value
        if self.cache is not None:
            self.cache.put(key, value)

    def _eval(self, current: Node, paths: dict, where: str) -> Any:
        key = current.hash
        spec = current.primitive
        # A subtree reading the filtered image depends on the detection tree as well.
        context_key = self.filtered_key if current.reads_filtered else ""
        if key in self.memo:
            value = self.memo[key]
        elif spec.linear is not None:
            value = self.memo[key] = self._linear(current, spec.linear, paths, where, context_key)
        else:
            cached = spec.returns in _CACHED_KINDS and not self.keep
            cache_key = (self.clip_key, key, context_key)
            value = self._lookup(cache_key) if cached else None
            if value is None:
                inputs = [self._eval(child, paths, f"{where}/{i}_{child.op}")
                          for i, child in enumerate(current.children)]
                try:
                    value = apply_clip(spec, dict(current.params), inputs, self.ctx, self.count,
                                       filtered=self.filtered)
                except Exception as error:  # noqa: BLE001 - a failing candidate, not a crash
                    raise _Invalid(f"{where}: {type(error).__name__}: {error}") from None
                self._check(spec.returns, value, where)
                if cached:
                    self._store(cache_key, value)
            self.memo[key] = value
        if self.keep:
            self.outputs[paths.get(id(current), where)] = value
        return value

    def _linear(self, current: Node, linear: Linear, paths: dict, where: str, context_key: str) -> np.ndarray:
        """A linear node from its features (cached whatever its coefficients)."""
        (child,) = current.children
        params = dict(current.params)
        cache_key = (self.clip_key, "features", child.hash, context_key, linear.feature_key(params))
        features = None if self.keep else self._lookup(cache_key)
        if features is None:
            image = self._eval(child, paths, f"{where}/0_{child.op}")
            try:
                features = np.stack([linear.features(image[t], **params) for t in range(self.count)]) \
                    if self.count else np.zeros((0, len(params.get("windows", ()))))
            except Exception as error:  # noqa: BLE001 - a failing candidate, not a crash
                raise _Invalid(f"{where}: {type(error).__name__}: {error}") from None
            if not self.keep:
                self._store(cache_key, features)
        self.features[current.hash] = features
        value = Linear.combine(*linear.coefficients(params), features)
        self._check(Kind.REAL, value, where)
        return value

    def _check(self, kind: Kind, value: Any, where: str) -> None:
        if kind in (Kind.REAL, Kind.COMMAND) and not np.isfinite(value).all():
            bad = int(np.flatnonzero(~np.isfinite(np.reshape(value, (self.count, -1))).all(axis=1))[0])
            raise _Invalid(f"{where}: non-finite value on frame {bad}")


def run_batched(program: Program, ctx: FrameContext, *, keep: bool = False,
                cache: SubtreeCache | None = None, clip_key: str = "",
                local: dict | None = None, features_of: tuple[Node, ...] = ()) -> BatchedResult:
    """Evaluate ``program`` on the clip context ``ctx`` (see :func:`~imitgp.evaluate.clip_context`).

    Parameters
    ----------
    keep : bool
        Return every node's output (for viewers; bypasses the cache).
    cache : SubtreeCache, optional
        Shared results of scalar subtrees, keyed by ``clip_key`` and subtree hash.
    local : dict, optional
        Scalar results and features of this clip kept by the caller between runs of
        related programs (a program and its fitted version), whatever the cache holds.
    features_of : tuple of Node
        Linear nodes of the command tree whose features the result must hold even
        where a cached ancestor made computing them unnecessary (for fitting).

    Never raises for a bad program or bad values: see :class:`BatchedResult`.
    """
    count = len(ctx.dt)
    evaluator = _ClipEvaluator(ctx, count, keep, cache, clip_key, local)
    with np.errstate(all="ignore"):  # overflow and 0/0 become inf/NaN, caught below
        return _run(program, ctx, evaluator, count, keep, features_of)


def _run(program: Program, ctx: FrameContext, evaluator: _ClipEvaluator, count: int,
         keep: bool, features_of: tuple[Node, ...] = ()) -> BatchedResult:
    uses_command = None
    try:
        if program.structure == "restricted":
            detection = program.trees["detection"]
            uses_command = np.asarray(evaluator.run(detection, "detection"), bool)
            source = filtered_image_node(detection)
            if source is not None:  # computed unless the detection's scalar came from the cache
                evaluator.filtered_key = source.hash
                evaluator.filtered = evaluator.memo.get(source.hash)
                if evaluator.filtered is None:
                    evaluator.filtered = evaluator._eval(source, {}, "detection/filtered")
        command = np.asarray(evaluator.run(program.trees["command"], "command"), np.float64)
        for wanted in features_of:
            if wanted.hash not in evaluator.features:
                evaluator._eval(wanted, {}, f"command/{wanted.op}")
        forward, yaw = compose(program, command, uses_command, ctx)
        if not (np.isfinite(forward).all() and np.isfinite(yaw).all()):
            raise _Invalid("command: non-finite value after scaling")
    except _Invalid as invalid:
        nan = np.full(count, np.nan)
        return BatchedResult(nan, nan.copy(), False, str(invalid), evaluator.outputs if keep else None,
                             features=evaluator.features)
    return BatchedResult(forward, yaw, True, None, evaluator.outputs if keep else None, command,
                         uses_command, evaluator.features)
