"""Unit conversions between the files (SI, ROS) and the controllers (the paper's units).

Files hold forward speed in m/s and yaw rate in rad/s (REP 103: x forward, yaw
positive to the left, counter-clockwise seen from above). Controllers, objectives
and Table 1's parameter distributions use cm/s and deg/s, target distance in cm and
direction in degrees. Every crossing between the two goes through these functions.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "CM_PER_M",
    "cmps_to_mps",
    "degps_to_radps",
    "m_to_cm",
    "mps_to_cmps",
    "rad_to_deg",
    "radps_to_degps",
]

CM_PER_M = 100.0
_DEG_PER_RAD = 180.0 / math.pi


def mps_to_cmps(speed: ArrayLike) -> np.ndarray:
    """Forward speed from m/s (files) to cm/s (controllers)."""
    return np.asarray(speed, dtype=np.float64) * CM_PER_M


def cmps_to_mps(speed: ArrayLike) -> np.ndarray:
    """Forward speed from cm/s (controllers) to m/s (files)."""
    return np.asarray(speed, dtype=np.float64) / CM_PER_M


def radps_to_degps(rate: ArrayLike) -> np.ndarray:
    """Yaw rate from rad/s (files) to deg/s (controllers); left stays positive."""
    return np.asarray(rate, dtype=np.float64) * _DEG_PER_RAD


def degps_to_radps(rate: ArrayLike) -> np.ndarray:
    """Yaw rate from deg/s (controllers) to rad/s (files); left stays positive."""
    return np.asarray(rate, dtype=np.float64) / _DEG_PER_RAD


def m_to_cm(distance: ArrayLike) -> np.ndarray:
    """Distance from m to cm (target distance terminal)."""
    return np.asarray(distance, dtype=np.float64) * CM_PER_M


def rad_to_deg(angle: ArrayLike) -> np.ndarray:
    """Angle from rad to degrees (target direction terminal)."""
    return np.asarray(angle, dtype=np.float64) * _DEG_PER_RAD
