"""The batched interpreter: programs on a whole clip, node by node, each distinct subtree once.

Every node produces its output for all T frames before its parent runs: images
and flows as lists of T frames (spatial filters run per frame in OpenCV, temporal
ones along time), REAL and BOOL as ``(T,)`` arrays, commands as ``(T, 2)``.

Sharing. Identical subtrees (same canonical hash) are computed once per clip:
within a program, and across the programs of a batch (:func:`run_programs`: a
generation's new programs on one clip share one memo; an entry is freed when the
last program using it is done). Across batches, a :class:`SubtreeCache` keeps
results within a byte budget: scalar series (REAL, BOOL), the features of linear
nodes (the window integral's window means, whatever its coefficients), and images
and flows, evicted by least value (GreedyDual-Size: recomputation cost per byte,
aged by recency). The cache changes no value: objectives are identical with and
without it (tested).

Then the command tree's output is scaled (the program's ``scaling``), switched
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

import heapq
import itertools
import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from imitgp.evaluate._nodes import apply_clip
from imitgp.program.structures import GOAL_MAX_YAW
from imitgp.program.tree import Node, Program, filtered_image_node, walk
from imitgp.kinds import Kind
from imitgp.registry import FrameContext, Linear

__all__ = ["BatchedResult", "SubtreeCache", "compose", "goal_command", "run_batched", "run_programs"]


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
    goal : (float64[T], float64[T]) or None
        The restricted structure's go-to-goal command (forward, yaw) on every frame.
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
    goal: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)
    features: dict[str, np.ndarray] = field(default_factory=dict, repr=False)


class _Invalid(Exception):
    pass


# REAL and BOOL series and linear features: small, and their subtrees hold most of the work.
_SCALAR_KINDS = (Kind.REAL, Kind.BOOL)
# Images and flows: large; kept across batches while the budget allows.
_PICTURE_KINDS = (Kind.IMAGE, Kind.FLOW)
_ENTRY_OVERHEAD = 200  # bytes counted per entry besides its arrays


def _nbytes(value: Any) -> int:
    if isinstance(value, np.ndarray):
        return value.nbytes
    return sum(v.nbytes for v in value)


class SubtreeCache:
    """Subtree results by (clip, canonical hash, context), within ``max_bytes``.

    Eviction is GreedyDual-Size (Cao & Irani 1997): an entry's priority is
    ``L + cost / bytes`` (``cost``: the seconds its computation took), refreshed on
    every hit; the entry of least priority goes first and ``L`` rises to its
    priority, so what was not used for long ages out whatever its cost, and among
    recent entries the cheapest to recompute per byte go first: scalar series
    (a few hundred bytes for a subtree that took milliseconds) stay, the images of
    a cheap filter go before the flows of Horn-Schunck.

    Attributes
    ----------
    hits, misses : int
        Lookups that found, or did not find, their entry.
    bytes : int
        What the entries hold now.
    """

    def __init__(self, max_bytes: int = 64 << 20) -> None:
        self.max_bytes = max_bytes
        self.bytes = 0
        self.hits = self.misses = 0
        self._items: dict = {}  # key -> [value, bytes, cost, priority]
        self._heap: list = []  # (priority, order, key); stale entries skipped
        self._order = itertools.count()
        self._floor = 0.0  # L

    def __len__(self) -> int:
        return len(self._items)

    def __contains__(self, key) -> bool:
        found = key in self._items
        self.hits += found
        self.misses += not found
        return found

    def get(self, key):
        entry = self._items[key]
        entry[3] = self._floor + entry[2] / entry[1]
        heapq.heappush(self._heap, (entry[3], next(self._order), key))
        return entry[0]

    def put(self, key, value: Any, cost: float = 1e-3) -> None:
        if key in self._items or self.max_bytes <= 0:
            return
        if isinstance(value, np.ndarray):
            value = np.array(value)  # a private copy: callers must not see it change
            value.setflags(write=False)
        else:  # frames of an image or flow: shared, never written (primitives do not mutate inputs)
            value = tuple(value)
        size = _nbytes(value) + _ENTRY_OVERHEAD
        if size > self.max_bytes:
            return
        priority = self._floor + max(cost, 1e-9) / size
        self._items[key] = [value, size, max(cost, 1e-9), priority]
        heapq.heappush(self._heap, (priority, next(self._order), key))
        self.bytes += size
        while self.bytes > self.max_bytes and self._heap:
            priority, _, old = heapq.heappop(self._heap)
            entry = self._items.get(old)
            if entry is None or entry[3] != priority:
                continue  # stale: the entry was refreshed or removed
            del self._items[old]
            self.bytes -= entry[1]
            self._floor = priority

    def stats(self) -> dict:
        """Hits, misses, entries and bytes, for progress displays and run records."""
        return {"hits": self.hits, "misses": self.misses, "entries": len(self._items), "bytes": self.bytes}


def goal_command(program: Program, ctx: FrameContext) -> tuple[np.ndarray, np.ndarray]:
    """The restricted structure's go-to-goal command over the context's frames."""
    direction = np.asarray(ctx.target_direction, np.float64)
    forward = np.full(direction.shape, float(program.params["goal_speed"]))
    yaw = np.clip(program.params["goal_gain"] * direction, -GOAL_MAX_YAW, GOAL_MAX_YAW)
    return forward, yaw


def compose(program: Program, command: np.ndarray, uses_command: np.ndarray | None = None,
            goal: tuple[Any, Any] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The commands from the command tree's raw output: scaled, switched, bounded.

    ``command`` is ``[..., 2]`` (one frame or a clip); ``uses_command`` is where the
    restricted structure saw an obstacle and ``goal`` its go-to-goal command (None for
    the other structures).
    """
    forward, yaw = program.scale(command[..., 0], command[..., 1])
    if uses_command is not None:
        forward, yaw = np.where(uses_command, forward, goal[0]), np.where(uses_command, yaw, goal[1])
    return program.bound(np.asarray(forward, np.float64), np.asarray(yaw, np.float64))


class _ClipEvaluator:
    """One clip's evaluation state: the memo shared by the programs run on it, and the
    state of the program running now."""

    def __init__(self, ctx: FrameContext, keep: bool, cache: SubtreeCache | None = None,
                 clip_key: str = "") -> None:
        self.ctx, self.count, self.keep = ctx, len(ctx.dt), keep
        self.cache, self.clip_key = (None if keep else cache), clip_key
        self.memo: dict[tuple[str, str], Any] = {}  # (hash, context) -> value, for this clip
        # ("table", input hash, context) of inputs that several linear nodes read: their
        # tables (integral images) are kept in the memo and computed once
        self.shared_tables: set = set()
        self.begin()

    def begin(self) -> None:
        """A new program: its outputs, features and filtered image start empty."""
        self.outputs: dict[str, Any] = {}
        self.features: dict[str, np.ndarray] = {}
        self.filtered: Any = None
        self.filtered_key = ""  # hash of the node that made ``filtered`` (part of keys)

    def run(self, root: Node, prefix: str) -> Any:
        paths = {id(n): p for p, n in walk(root, prefix)} if self.keep else {}
        return self._eval(root, paths, f"{prefix}/{root.op}")

    def _lookup(self, key):
        if self.cache is not None and key in self.cache:
            return self.cache.get(key)
        return None

    def _eval(self, current: Node, paths: dict, where: str) -> Any:
        spec = current.primitive
        # A subtree reading the filtered image depends on the detection tree as well.
        context_key = self.filtered_key if current.reads_filtered else ""
        key = (current.hash, context_key)
        if key in self.memo:
            value = self.memo[key]
            if spec.linear is not None:
                self.features[current.hash] = self.memo[("features",) + key]
        elif spec.linear is not None:
            value = self.memo[key] = self._linear(current, spec.linear, paths, where, context_key)
        else:
            cached = self.cache is not None and (spec.returns in _SCALAR_KINDS or spec.returns in _PICTURE_KINDS)
            cache_key = (self.clip_key, current.hash, context_key)
            value = self._lookup(cache_key) if cached else None
            if value is None:
                started = time.perf_counter()
                inputs = [self._eval(child, paths, f"{where}/{i}_{child.op}")
                          for i, child in enumerate(current.children)]
                try:
                    value = apply_clip(spec, dict(current.params), inputs, self.ctx, self.count,
                                       filtered=self.filtered)
                except Exception as error:  # noqa: BLE001 - a failing candidate, not a crash
                    raise _Invalid(f"{where}: {type(error).__name__}: {error}") from None
                self._check(spec.returns, value, where)
                if cached:
                    self.cache.put(cache_key, value, time.perf_counter() - started)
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
            started = time.perf_counter()
            image = self._eval(child, paths, f"{where}/0_{child.op}")
            table_key = ("table", child.hash, context_key)
            try:
                if not self.count:
                    features = np.zeros((0, len(params.get("windows", ()))))
                elif linear.table_features is not None and table_key in self.shared_tables:
                    features = linear.table_features(self._table(linear, image, table_key), **params)
                else:
                    features = np.stack([linear.features(image[t], **params) for t in range(self.count)])
            except Exception as error:  # noqa: BLE001 - a failing candidate, not a crash
                raise _Invalid(f"{where}: {type(error).__name__}: {error}") from None
            if not self.keep and self.cache is not None:
                self.cache.put(cache_key, features, time.perf_counter() - started)
        self.features[current.hash] = features
        self.memo[("features", current.hash, context_key)] = features
        value = Linear.combine(*linear.coefficients(params), features)
        self._check(Kind.REAL, value, where)
        return value

    def _table(self, linear: Linear, image: Any, key: tuple) -> Any:
        """The linear primitive's table of a shared input ``image``, computed once (the memo
        frees it with the input's last reader)."""
        table = self.memo.get(key)
        if table is None:
            table = self.memo[key] = linear.table(image)
        return table

    def _check(self, kind: Kind, value: Any, where: str) -> None:
        if kind in (Kind.REAL, Kind.COMMAND) and not np.isfinite(value).all():
            bad = int(np.flatnonzero(~np.isfinite(np.reshape(value, (self.count, -1))).all(axis=1))[0])
            raise _Invalid(f"{where}: non-finite value on frame {bad}")


def _filtered_hash(program: Program) -> str:
    """The hash of the node making the restricted structure's filtered image ("" if none)."""
    switch = program.shape.switch
    source = filtered_image_node(program.trees[switch]) if switch else None
    return source.hash if source is not None else ""


def _memo_keys(program: Program) -> set[tuple[str, str]]:
    """The memo keys a program's run uses (features and tables of its linear nodes included)."""
    filtered = _filtered_hash(program)
    keys: set[tuple[str, str]] = set()
    for _, current in program.nodes():
        context = filtered if current.reads_filtered else ""
        keys.add((current.hash, context))
        if current.primitive.linear is not None:
            keys.add(("features", current.hash, context))  # type: ignore[arg-type]
            if current.primitive.linear.table is not None:
                keys.add(("table", current.children[0].hash, context))  # type: ignore[arg-type]
    return keys


def _shared_tables(programs: Sequence[Program]) -> set:
    """The table keys of inputs that more than one distinct linear node reads."""
    readers: dict[tuple, set] = {}
    for program in programs:
        filtered = _filtered_hash(program)
        for _, current in program.nodes():
            linear = current.primitive.linear
            if linear is not None and linear.table is not None:
                context = filtered if current.reads_filtered else ""
                readers.setdefault(("table", current.children[0].hash, context), set()).add(current.hash)
    return {key for key, nodes in readers.items() if len(nodes) > 1}


def run_batched(program: Program, ctx: FrameContext, *, keep: bool = False,
                cache: SubtreeCache | None = None, clip_key: str = "",
                features_of: tuple[Node, ...] = ()) -> BatchedResult:
    """Evaluate ``program`` on the clip context ``ctx`` (see :func:`~imitgp.evaluate.clip_context`).

    Parameters
    ----------
    keep : bool
        Return every node's output (for viewers; bypasses the cache).
    cache : SubtreeCache, optional
        Results of subtrees seen before, keyed by ``clip_key`` and subtree hash.
    features_of : tuple of Node
        Linear nodes of the command tree whose features the result must hold even
        where a cached ancestor made computing them unnecessary (for fitting).

    Never raises for a bad program or bad values: see :class:`BatchedResult`.
    """
    evaluator = _ClipEvaluator(ctx, keep, cache, clip_key)
    evaluator.shared_tables = _shared_tables([program])
    with np.errstate(all="ignore"):  # overflow and 0/0 become inf/NaN, caught below
        return _run(program, ctx, evaluator, keep, features_of)


def run_programs(programs: Sequence[Program], ctx: FrameContext, *, cache: SubtreeCache | None = None,
                 clip_key: str = "", features_of: Sequence[tuple[Node, ...]] | None = None,
                 skip: Sequence[bool] | None = None) -> list[BatchedResult | None]:
    """Evaluate several programs on one clip, each distinct subtree once.

    The programs share one memo for the clip; an entry is freed as soon as the last
    program using it has run, so the clip's memory holds what is still to be used.
    ``features_of[k]`` is :func:`run_batched`'s ``features_of`` for program k; a
    program with ``skip[k]`` is not run (its result is None).
    """
    counts: Counter = Counter()
    keys = [_memo_keys(p) for p in programs]
    for mine in keys:
        counts.update(mine)
    evaluator = _ClipEvaluator(ctx, False, cache, clip_key)
    evaluator.shared_tables = _shared_tables([p for k, p in enumerate(programs) if skip is None or not skip[k]])
    out: list[BatchedResult | None] = []
    with np.errstate(all="ignore"):
        for k, program in enumerate(programs):
            if skip is None or not skip[k]:
                evaluator.begin()
                out.append(_run(program, ctx, evaluator, False, features_of[k] if features_of else ()))
            else:
                out.append(None)
            for key in keys[k]:
                counts[key] -= 1
                if counts[key] <= 0:
                    evaluator.memo.pop(key, None)
    return out


def _run(program: Program, ctx: FrameContext, evaluator: _ClipEvaluator, keep: bool,
         features_of: tuple[Node, ...] = ()) -> BatchedResult:
    count = evaluator.count
    uses_command = goal = None
    try:
        switch = program.shape.switch
        if switch:
            detection = program.trees[switch]
            uses_command = np.asarray(evaluator.run(detection, switch), bool)
            source = filtered_image_node(detection)
            if source is not None:  # computed unless the detection's scalar came from the cache
                evaluator.filtered_key = source.hash
                evaluator.filtered = evaluator.memo.get((source.hash, ""))
                if evaluator.filtered is None:
                    evaluator.filtered = evaluator._eval(source, {}, "detection/filtered")
            goal = goal_command(program, ctx)
        command = np.asarray(evaluator.run(program.trees["command"], "command"), np.float64)
        for wanted in features_of:
            if wanted.hash not in evaluator.features:
                evaluator._eval(wanted, {}, f"command/{wanted.op}")
        forward, yaw = compose(program, command, uses_command, goal)
        if not (np.isfinite(forward).all() and np.isfinite(yaw).all()):
            raise _Invalid("command: non-finite value after scaling")
    except _Invalid as invalid:
        nan = np.full(count, np.nan)
        return BatchedResult(nan, nan.copy(), False, str(invalid), evaluator.outputs if keep else None,
                             features=dict(evaluator.features))
    return BatchedResult(forward, yaw, True, None, evaluator.outputs if keep else None, command,
                         uses_command, goal, dict(evaluator.features))
