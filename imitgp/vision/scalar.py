"""Scalars, booleans, terminals and the command (sec. 3.2-3.3, Table 2).

REAL and BOOL values are one number per frame; every ``map`` primitive here works
elementwise on arrays, which is how the batched interpreter runs a whole clip at
once. Division is protected: a divisor smaller than :data:`DIVIDE_EPSILON` in
magnitude gives 1 (Koza's convention).
"""

from __future__ import annotations

from collections import deque
from typing import Annotated

import numpy as np

from imitgp.kinds import Kind, Normal
from imitgp.registry import Bool, FrameContext, Real, primitive

DIVIDE_EPSILON = 1e-6


@primitive(returns=Kind.REAL, symbol="REAL", mode="terminal")
def scalarConstant(*, value: Annotated[float, Normal(0.0, 50.0)], ctx: FrameContext):
    """A constant (Table 1: Normal(0, 50))."""
    return np.full(np.shape(ctx.dt), value, np.float64)


@primitive(returns=Kind.REAL, symbol="REAL")
def add(a: Real, b: Real):
    """a + b."""
    return np.add(a, b)


@primitive(returns=Kind.REAL, symbol="REAL")
def subtract(a: Real, b: Real):
    """a - b."""
    return np.subtract(a, b)


@primitive(returns=Kind.REAL, symbol="REAL")
def multiply(a: Real, b: Real):
    """a * b."""
    return np.multiply(a, b)


@primitive(returns=Kind.REAL, symbol="REAL")
def divide(a: Real, b: Real):
    """Protected division: a / b, or 1 where |b| < 1e-6."""
    b = np.asarray(b, np.float64)
    safe = np.abs(b) >= DIVIDE_EPSILON
    return np.where(safe, np.divide(a, np.where(safe, b, 1.0)), 1.0)


@primitive(returns=Kind.REAL, symbol="REAL", mode="recurrent")
def temporalRegularize(state: deque | None, x: Real, *,
                       n: Annotated[int, Normal(1.0, 3.0, 1, 100, integer=True)]):
    """Mean of the last n values (fewer at the start of a clip)."""
    window = deque(maxlen=n) if state is None else state
    window.append(float(x))
    return window, np.float64(sum(window) / len(window))


@primitive(returns=Kind.REAL, symbol="REAL")
def ifThenElse(a: Real, b: Real, c: Real, d: Real):
    """c if a > b, else d (structure-free controllers, sec. 3.3)."""
    return np.where(np.greater(a, b), c, d).astype(np.float64)


@primitive(returns=Kind.BOOL, symbol="BOOL")
def scalarThreshold(x: Real, *, level: Annotated[float, Normal(0.0, 50.0)]):
    """Obstacle test: True when x is above ``level`` (restricted structure, sec. 3.3)."""
    return np.greater(x, level)


@primitive(returns=Kind.BOOL, symbol="BOOL", name="not")
def not_(x: Bool):
    """Logical negation."""
    return np.logical_not(x)


@primitive(returns=Kind.IMAGE, symbol="IMAGE", mode="terminal", reads=("image",))
def videoImage(*, ctx: FrameContext):
    """The camera image."""
    return ctx.image


@primitive(returns=Kind.IMAGE, symbol="IMAGE", mode="terminal", reads=("filtered",))
def previouslyFilteredImage(*, ctx: FrameContext):
    """The image filtered by the obstacle-detection tree (restricted structure only)."""
    return ctx.filtered


@primitive(returns=Kind.REAL, symbol="REAL", mode="terminal", reads=("target_distance",))
def targetDistance(*, ctx: FrameContext):
    """Distance to the target, cm."""
    return np.asarray(ctx.target_distance, np.float64)


@primitive(returns=Kind.REAL, symbol="REAL", mode="terminal", reads=("target_direction",))
def targetDirection(*, ctx: FrameContext):
    """Direction of the target, degrees, left positive."""
    return np.asarray(ctx.target_direction, np.float64)


@primitive(returns=Kind.COMMAND, symbol="COMMAND")
def directMove(forward: Real, yaw: Real):
    """The motor command: forward speed (cm/s) and yaw rate (deg/s, left positive)."""
    return np.stack(np.broadcast_arrays(np.asarray(forward, np.float64), np.asarray(yaw, np.float64)), axis=-1)
