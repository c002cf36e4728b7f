"""Value types of programs and the parameter distributions of Table 1.

Types (DESIGN.md "Programs"): IMAGE (float32 gray levels, ``[H, W]``), FLOW
(float32 ``[H, W, 2]``, pixels per frame), REAL and BOOL (one value per frame),
COMMAND (forward cm/s, yaw deg/s).

A parameter is declared with its distribution, range and unit; the same object
samples it (generation, mutation), checks it (loading a program) and describes it
(docs, the viewer). Normal distributions are truncated to their range by
resampling (Table 1 gives min/max for most), with a clip after many misses.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["Choice", "Kind", "Normal", "Param", "Uniform", "Window", "WindowPairs"]

_RESAMPLE_TRIES = 64


class Kind(enum.Enum):
    """The type of a value flowing along a tree edge."""

    IMAGE = "IMAGE"
    FLOW = "FLOW"
    REAL = "REAL"
    BOOL = "BOOL"
    COMMAND = "COMMAND"

    def __repr__(self) -> str:
        return self.value


class Param:
    """Base of parameter declarations: sample, check, describe."""

    unit: str = ""

    def sample(self, rng: np.random.Generator) -> Any:  # pragma: no cover - abstract
        raise NotImplementedError

    def check(self, value: Any) -> str | None:
        """None when ``value`` is valid, else why not (a short phrase)."""
        raise NotImplementedError  # pragma: no cover

    def to_json(self, value: Any) -> Any:
        return value

    def normalize(self, value: Any) -> Any:
        """The canonical form of a valid value (1 -> 1.0 for a real), so equal values hash equal."""
        return value

    def perturb(self, value: Any, rng: np.random.Generator, scale: float) -> Any:
        """A value near ``value`` (parameter mutation, beyond the paper): a Gaussian step of
        ``scale`` standard deviations (normal) or ``scale / 2`` of the range (uniform), kept
        in range; a choice is redrawn with probability ``scale``."""
        return value

    def from_json(self, value: Any) -> Any:
        """The value from its JSON form; ValueError (a short phrase) when it cannot be one."""
        return value

    def describe(self) -> str:  # pragma: no cover - abstract
        raise NotImplementedError


def _check_number(value: Any, lo: float, hi: float, integer: bool) -> str | None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return f"must be a number, got {value!r}"
    if not math.isfinite(value):
        return f"must be finite, got {value!r}"
    if integer and int(value) != value:
        return f"must be an integer, got {value!r}"
    if not lo <= value <= hi:
        return f"= {value!r} is outside [{lo:g}, {hi:g}]"
    return None


def _step(value: float, rng: np.random.Generator, sigma: float, lo: float, hi: float, integer: bool):
    moved = value + rng.normal(0.0, sigma if math.isfinite(sigma) and sigma > 0 else 1.0)
    if integer:
        moved = round(moved)
    moved = min(max(moved, lo), hi)
    return int(moved) if integer else float(moved)


def _normalize_number(value: Any, integer: bool) -> Any:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return value  # check() explains
    return int(value) if integer and int(value) == value else float(value)


@dataclass(frozen=True)
class Normal(Param):
    """Normal(mean, std) truncated to [lo, hi] (unbounded by default)."""

    mean: float
    std: float
    lo: float = -math.inf
    hi: float = math.inf
    unit: str = ""
    integer: bool = False

    def sample(self, rng: np.random.Generator) -> float | int:
        for _ in range(_RESAMPLE_TRIES):
            value = rng.normal(self.mean, self.std)
            if self.integer:
                value = round(value)
            if self.lo <= value <= self.hi:
                break
        else:
            value = min(max(value, self.lo), self.hi)
        return int(value) if self.integer else float(value)

    def check(self, value: Any) -> str | None:
        return _check_number(value, self.lo, self.hi, self.integer)

    def normalize(self, value: Any) -> Any:
        return _normalize_number(value, self.integer)

    def perturb(self, value: Any, rng: np.random.Generator, scale: float) -> Any:
        return _step(value, rng, scale * self.std, self.lo, self.hi, self.integer)

    def describe(self) -> str:
        bounds = "" if (self.lo, self.hi) == (-math.inf, math.inf) else f" in [{self.lo:g}, {self.hi:g}]"
        return f"{'integer ' if self.integer else ''}Normal({self.mean:g}, {self.std:g}){bounds} {self.unit}".strip()


@dataclass(frozen=True)
class Uniform(Param):
    """Uniform on [lo, hi] (integers lo..hi inclusive when ``integer``)."""

    lo: float
    hi: float
    unit: str = ""
    integer: bool = False

    def sample(self, rng: np.random.Generator) -> float | int:
        if self.integer:
            return int(rng.integers(int(self.lo), int(self.hi) + 1))
        return float(rng.uniform(self.lo, self.hi))

    def check(self, value: Any) -> str | None:
        return _check_number(value, self.lo, self.hi, self.integer)

    def normalize(self, value: Any) -> Any:
        return _normalize_number(value, self.integer)

    def perturb(self, value: Any, rng: np.random.Generator, scale: float) -> Any:
        return _step(value, rng, scale * (self.hi - self.lo) / 2, self.lo, self.hi, self.integer)

    def describe(self) -> str:
        return f"{'integer ' if self.integer else ''}Uniform[{self.lo:g}, {self.hi:g}] {self.unit}".strip()


@dataclass(frozen=True)
class Choice(Param):
    """One of a few values, equally likely."""

    values: tuple

    def sample(self, rng: np.random.Generator) -> Any:
        return self.values[int(rng.integers(len(self.values)))]

    def check(self, value: Any) -> str | None:
        return None if value in self.values else f"= {value!r} is not one of {list(self.values)}"

    def perturb(self, value: Any, rng: np.random.Generator, scale: float) -> Any:
        return self.sample(rng) if rng.random() < scale else value

    def describe(self) -> str:
        return "one of " + ", ".join(map(str, self.values))


@dataclass(frozen=True)
class Window:
    """One window pair of formula (1), coordinates relative to the image size.

    The left window spans x in [min(x1, x2), max(x1, x2)] of the width (within the
    left half) and y likewise of the height; its mirror spans ``1 - x``.
    """

    x1: float
    x2: float
    y1: float
    y2: float
    sign: str  # '+' : mu_L + mu_R ; '-' : mu_L - mu_R
    alpha: float


_WINDOW_X = Uniform(0.0, 0.5)
_WINDOW_Y = Uniform(0.0, 1.0)
_WINDOW_ALPHA = Normal(0.0, 3.0)
_WINDOW_SIGN = Choice(("+", "-"))


@dataclass(frozen=True)
class WindowPairs(Param):
    """The window pairs of ``windowsIntegralCompute`` (Table 1, "Window").

    The number of pairs is ``1 + Poisson(mean_extra)`` capped at ``max_pairs``
    (the paper leaves it open); each pair draws x1, x2 ~ U(0, 0.5), y1, y2 ~ U(0, 1),
    alpha_i ~ N(0, 3) and the operator + or - with equal odds (or only the operators
    ``signs`` allows: ``("+",)`` for a value that stays the same when the image is mirrored).
    """

    mean_extra: float = 1.5
    max_pairs: int = 8
    signs: tuple[str, ...] = ("+", "-")

    @property
    def _sign(self) -> Choice:
        return _WINDOW_SIGN if self.signs == _WINDOW_SIGN.values else Choice(self.signs)

    def sample(self, rng: np.random.Generator) -> tuple[Window, ...]:
        count = min(1 + int(rng.poisson(self.mean_extra)), self.max_pairs)
        return tuple(
            Window(_WINDOW_X.sample(rng), _WINDOW_X.sample(rng), _WINDOW_Y.sample(rng),
                   _WINDOW_Y.sample(rng), self._sign.sample(rng), _WINDOW_ALPHA.sample(rng))
            for _ in range(count)
        )

    def check(self, value: Any) -> str | None:
        if not isinstance(value, tuple) or not value:
            return "must be a non-empty list of window pairs"
        if len(value) > self.max_pairs:
            return f"has {len(value)} pairs, more than {self.max_pairs}"
        for i, w in enumerate(value):
            for name, spec in (("x1", _WINDOW_X), ("x2", _WINDOW_X), ("y1", _WINDOW_Y),
                               ("y2", _WINDOW_Y), ("alpha", _WINDOW_ALPHA), ("sign", self._sign)):
                problem = spec.check(getattr(w, name))
                if problem:
                    return f"pair {i}: {name} {problem}"
        return None

    def normalize(self, value: Any) -> Any:
        if not isinstance(value, tuple):
            return value
        try:
            return tuple(Window(float(w.x1), float(w.x2), float(w.y1), float(w.y2), w.sign, float(w.alpha))
                         for w in value)
        except (AttributeError, TypeError, ValueError):
            return value

    def perturb(self, value: tuple[Window, ...], rng: np.random.Generator, scale: float) -> tuple[Window, ...]:
        return tuple(Window(_WINDOW_X.perturb(w.x1, rng, scale), _WINDOW_X.perturb(w.x2, rng, scale),
                            _WINDOW_Y.perturb(w.y1, rng, scale), _WINDOW_Y.perturb(w.y2, rng, scale),
                            self._sign.perturb(w.sign, rng, scale / 4),
                            _WINDOW_ALPHA.perturb(w.alpha, rng, scale)) for w in value)

    def to_json(self, value: tuple[Window, ...]) -> list[dict]:
        return [{"x1": w.x1, "x2": w.x2, "y1": w.y1, "y2": w.y2, "sign": w.sign, "alpha": w.alpha}
                for w in value]

    def from_json(self, value: Any) -> Any:
        if not isinstance(value, list):
            return value  # check() explains
        pairs = []
        for i, w in enumerate(value):
            try:
                pairs.append(Window(float(w["x1"]), float(w["x2"]), float(w["y1"]), float(w["y2"]),
                                    str(w["sign"]), float(w["alpha"])))
            except KeyError as missing:
                raise ValueError(f"pair {i} lacks {missing}") from None
            except (TypeError, ValueError):
                raise ValueError(f"pair {i} must be an object of numbers x1, x2, y1, y2, alpha and a sign, "
                                 f"got {w!r}"[:160]) from None
        return tuple(pairs)

    def describe(self) -> str:
        signs = "" if self.signs == _WINDOW_SIGN.values else f", operator {' or '.join(self.signs)} only"
        return f"1 + Poisson({self.mean_extra:g}) window pairs (at most {self.max_pairs}{signs})"
