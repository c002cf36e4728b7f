"""The pinhole camera model of a dataset: intrinsics, field of view, resizing.

A ``Camera`` is what ``sensor_msgs/msg/CameraInfo`` carries that imitgp uses: image
size and the intrinsic matrix K (no distortion: images are stored rectified or the
distortion is ignored). Optical flow de-rotation (``K R K^-1``) and the viewer need
it; the field of view tells a user what lens the controller was evolved for.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["MAX_SIDE", "Camera", "check_hfov"]

MAX_SIDE = 8192  # pixels: larger frames are a mistake here (and tens of GB per clip)


def check_hfov(hfov_deg: float, what: str = "field of view") -> float:
    """``hfov_deg`` if it is a horizontal field of view in (0, 180) degrees, else ValueError."""
    if not (isinstance(hfov_deg, (int, float)) and 0.0 < hfov_deg < 180.0):
        raise ValueError(f"{what} must be in (0, 180) degrees, got {hfov_deg}")
    return float(hfov_deg)


@dataclass(frozen=True)
class Camera:
    """Pinhole intrinsics of a camera (no distortion).

    Attributes
    ----------
    width, height : int
        Image size in pixels.
    fx, fy : float
        Focal lengths in pixels.
    cx, cy : float
        Principal point in pixels (0 at the centre of the top-left pixel).
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    def __post_init__(self) -> None:
        if not (1 <= self.width <= MAX_SIDE and 1 <= self.height <= MAX_SIDE):
            raise ValueError(f"camera size must be 1..{MAX_SIDE} pixels a side, got {self.width}x{self.height}")
        if not (self.fx > 0 and self.fy > 0 and math.isfinite(self.fx) and math.isfinite(self.fy)):
            raise ValueError(f"focal lengths must be positive, got fx={self.fx}, fy={self.fy}")

    @classmethod
    def from_hfov(cls, width: int, height: int, hfov_deg: float) -> Camera:
        """Square-pixel camera of a given horizontal field of view, centred principal point.

        Parameters
        ----------
        width, height : int
            Image size in pixels.
        hfov_deg : float
            Horizontal field of view in degrees, in (0, 180).
        """
        check_hfov(hfov_deg, "horizontal field of view")
        f = (width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
        return cls(width, height, f, f, (width - 1) / 2.0, (height - 1) / 2.0)

    @classmethod
    def from_k(cls, width: int, height: int, k: np.ndarray | list[float]) -> Camera:
        """Camera from a row-major 3x3 intrinsic matrix (CameraInfo ``k``)."""
        k = np.asarray(k, dtype=np.float64).reshape(3, 3)
        return cls(int(width), int(height), float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2]))

    @property
    def k(self) -> np.ndarray:
        """The 3x3 intrinsic matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def hfov_deg(self) -> float:
        """Horizontal field of view in degrees."""
        return math.degrees(2.0 * math.atan2(self.width / 2.0, self.fx))

    @property
    def vfov_deg(self) -> float:
        """Vertical field of view in degrees."""
        return math.degrees(2.0 * math.atan2(self.height / 2.0, self.fy))

    def resized(self, width: int, height: int) -> Camera:
        """The same lens seen through an image resized to ``width`` x ``height``."""
        sx, sy = width / self.width, height / self.height
        # Pixel centres map as (u + 0.5) * s - 0.5, as cv2.resize does.
        return Camera(
            width,
            height,
            self.fx * sx,
            self.fy * sy,
            (self.cx + 0.5) * sx - 0.5,
            (self.cy + 0.5) * sy - 0.5,
        )

    @classmethod
    def from_dict(cls, data) -> Camera:
        """The inverse of :meth:`to_dict` (derived fields ignored); KeyError/ValueError if malformed."""
        return cls(int(data["width"]), int(data["height"]), float(data["fx"]), float(data["fy"]),
                   float(data["cx"]), float(data["cy"]))

    def to_dict(self) -> dict[str, float | int]:
        """Plain-JSON form (for program provenance and ``datasets info --json``)."""
        return {
            "width": self.width,
            "height": self.height,
            "fx": self.fx,
            "fy": self.fy,
            "cx": self.cx,
            "cy": self.cy,
            "hfov_deg": round(self.hfov_deg, 3),
            "vfov_deg": round(self.vfov_deg, 3),
        }
