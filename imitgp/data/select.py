"""Choosing a dataset's clips: select, cut, and split into train, validation and test.

What a recipe's ``[dataset]`` table and ``imitgp eval --clips`` say, in order:

1. ``clips``: which stored clips to use (names or globs such as ``seg-001*``; empty: all);
2. ``clip_seconds``: cut each of them into pieces of that length, named
   ``<clip>/000``, ``<clip>/001``... (0: as stored);
3. ``test``: the clips (or pieces) set aside for the final test, by name, glob
   (matched against a piece's name and against the clip it was cut from, so
   ``seg-002`` or ``seg-002/*`` take all its pieces) or time range ``"START:END"``
   in seconds from the start of the dataset (as ``datasets info`` lists clip
   starts; either end may be left out: ``"38.9:"``), a piece belonging to the
   range that holds its middle;
4. ``validation``: from what is left, explicit names/globs/ranges, or a fraction
   taken evenly spread (every k-th);
5. the rest is the training set.

A pattern that matches nothing is an error naming it: a typo never silently
moves a clip from one set to another.
"""

from __future__ import annotations

import fnmatch
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from imitgp.data.format import ClipInfo
from imitgp.data.reader import Dataset
from imitgp.errors import DatasetError

__all__ = ["ClipSplit", "choose_clips", "matching_clips", "parse_time_range", "split_clips"]

_RANGE = re.compile(r"^\s*([-+0-9.eE]*)\s*:\s*([-+0-9.eE]*)\s*$")


@dataclass(frozen=True)
class ClipSplit:
    """The clips of each set (pieces when cut), in time order."""

    train: tuple[ClipInfo, ...]
    validation: tuple[ClipInfo, ...] = ()
    test: tuple[ClipInfo, ...] = ()


def parse_time_range(text: str) -> tuple[float, float] | None:
    """``"a:b"`` -> (a, b) seconds (an open end is +-inf); None when ``text`` is not a range."""
    found = _RANGE.match(text)
    if not found:
        return None
    try:
        start = float(found.group(1)) if found.group(1) else -math.inf
        end = float(found.group(2)) if found.group(2) else math.inf
    except ValueError:
        return None
    if math.isnan(start) or math.isnan(end) or not end > start:
        raise DatasetError(f"time range {text!r} must be START:END seconds with END > START")
    return start, end


def _parent(name: str) -> str:
    return name.rsplit("/", 1)[0] if "/" in name else name


def _matches(info: ClipInfo, pattern: str, origin_ns: int) -> bool:
    window = parse_time_range(pattern)
    if window is not None:
        middle = ((info.start_ns + info.end_ns) / 2 - origin_ns) / 1e9
        return window[0] <= middle < window[1]
    return fnmatch.fnmatchcase(info.name, pattern) or fnmatch.fnmatchcase(_parent(info.name), pattern)


def _take(pool: list[ClipInfo], patterns: Sequence[str], what: str, origin_ns: int,
          path: object) -> list[ClipInfo]:
    chosen = []
    for pattern in patterns:
        hits = [c for c in pool if _matches(c, pattern, origin_ns)]
        if not hits:
            shown = ", ".join(c.name for c in pool[:8]) + (" ..." if len(pool) > 8 else "")
            raise DatasetError(f"{path}: {what} {pattern!r} matches no clip (clips: {shown or 'none'})")
        chosen.extend(c for c in hits if c not in chosen)
    return sorted(chosen, key=lambda c: c.start_ns)


def choose_clips(ds: Dataset, *, clips: Sequence[str] = (), clip_seconds: float = 0.0) -> list[ClipInfo]:
    """Steps 1 and 2: the stored clips asked for, cut into pieces when ``clip_seconds`` > 0."""
    if not (math.isfinite(clip_seconds) and clip_seconds >= 0):
        raise DatasetError(f"clip length must be a finite number of seconds >= 0, got {clip_seconds}")
    stored = ds.clips
    chosen = _take(stored, clips, "clip", ds.start_ns, ds.path) if clips else stored
    if clip_seconds > 0:
        parents = {c.name for c in chosen}
        pieces = [p for p in ds.cut(seconds=clip_seconds) if _parent(p.name) in parents]
        if not pieces:
            raise DatasetError(f"{ds.path}: no clip is {clip_seconds:g} s long or longer, so cutting into "
                               f"pieces of {clip_seconds:g} s leaves none")
        chosen = pieces
    empty = [c.name for c in chosen if c.frames == 0]
    if empty:
        raise DatasetError(f"{ds.path}: clip {empty[0]!r} holds no frame; leave it out with [dataset] clips")
    return chosen


def matching_clips(ds: Dataset, patterns: Sequence[str], *, clip_seconds: float = 0.0) -> list[ClipInfo]:
    """The clips (pieces, when cut) matching any of ``patterns`` (names, globs, time ranges)."""
    return _take(choose_clips(ds, clip_seconds=clip_seconds), patterns, "clip", ds.start_ns, ds.path)


def split_clips(ds: Dataset, *, clips: Sequence[str] = (), clip_seconds: float = 0.0,
                test: Sequence[str] = (), validation: Sequence[str] = (),
                validation_fraction: float = 0.0) -> ClipSplit:
    """Every step: the train, validation and test sets (see the module docstring)."""
    pool = choose_clips(ds, clips=clips, clip_seconds=clip_seconds)
    test_set = _take(pool, test, "test clip", ds.start_ns, ds.path) if test else []
    rest = [c for c in pool if c not in test_set]
    if validation:
        validation_set = _take(rest, validation, "validation clip", ds.start_ns, ds.path)
    elif validation_fraction > 0 and rest:
        count = max(1, round(validation_fraction * len(rest)))
        picks = np.unique(np.linspace(0, len(rest) - 1, count + 2)[1:-1].round().astype(int))
        validation_set = [rest[k] for k in picks]
    else:
        validation_set = []
    train = [c for c in rest if c not in validation_set]
    if not train:
        raise DatasetError(f"{ds.path}: the test and validation sets leave no training clip")
    return ClipSplit(tuple(train), tuple(validation_set), tuple(test_set))
