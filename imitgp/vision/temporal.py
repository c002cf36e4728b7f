"""Temporal filters, IMAGE -> IMAGE (sec. 3.2): the last two frames, and a recursive mean.

On the first frame the previous frame is the first frame itself (DESIGN.md), so
``temporalDiff`` starts at 0 and ``temporalSum`` at twice the frame.
"""

from __future__ import annotations

from typing import Annotated

import cv2
import numpy as np

from imitgp.kinds import Kind, Uniform
from imitgp.registry import Image, primitive


@primitive(returns=Kind.IMAGE, symbol="TEMPORAL_FILTER", mode="pair")
def temporalMin(previous: np.ndarray, image: Image) -> np.ndarray:
    """Pixel-wise minimum of the last two frames."""
    return cv2.min(previous, image)


@primitive(returns=Kind.IMAGE, symbol="TEMPORAL_FILTER", mode="pair")
def temporalMax(previous: np.ndarray, image: Image) -> np.ndarray:
    """Pixel-wise maximum of the last two frames."""
    return cv2.max(previous, image)


@primitive(returns=Kind.IMAGE, symbol="TEMPORAL_FILTER", mode="pair")
def temporalSum(previous: np.ndarray, image: Image) -> np.ndarray:
    """Pixel-wise sum of the last two frames."""
    return cv2.add(previous, image)


@primitive(returns=Kind.IMAGE, symbol="TEMPORAL_FILTER", mode="pair")
def temporalDiff(previous: np.ndarray, image: Image) -> np.ndarray:
    """Pixel-wise difference of the last two frames, current minus previous."""
    return cv2.subtract(image, previous)


@primitive(returns=Kind.IMAGE, symbol="TEMPORAL_FILTER", mode="recurrent")
def recursiveMean(state: np.ndarray | None, image: Image, *,
                  alpha: Annotated[float, Uniform(0.01, 1.0)]) -> tuple[np.ndarray, np.ndarray]:
    """Recursive mean M_t = alpha I_t + (1 - alpha) M_{t-1}, with M_0 = I_0."""
    mean = image if state is None else cv2.addWeighted(image, alpha, state, 1.0 - alpha, 0.0)
    return mean, mean
