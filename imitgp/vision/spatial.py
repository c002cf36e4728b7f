"""Spatial filters, IMAGE -> IMAGE (Barate & Manzanera 2009, sec. 3.2; Table 1).

Images are float32 gray levels. Borders follow OpenCV's default
(``BORDER_REFLECT_101``, scipy.ndimage's ``mirror``). Kernels are applied by
correlation (``cv2.filter2D``), as printed in the paper. Every filter keeps the
image size except ``subsampling``; all accept images down to 1x1.
"""

from __future__ import annotations

import functools
import math
from typing import Annotated

import cv2
import numpy as np

from imitgp.kinds import Choice, Kind, Normal, Uniform
from imitgp.registry import Image, primitive

LAPLACIAN_KERNEL = np.array([[0, 1, 0], [1, -4, 1], [0, 1, 0]], np.float32)
# Sobel "vertical" (responds to vertical edges, d/dx) and "horizontal" (d/dy), as in the paper.
SOBEL_KERNELS = {
    "V": np.array([[-1, 0, 1], [-2, 0, 2], [-1, 0, 1]], np.float32),
    "H": np.array([[-1, -2, -1], [0, 0, 0], [1, 2, 1]], np.float32),
}
# Gabor: isotropic envelope, real (cosine) part; kernel half-size 3 sigma, at most 31.
GABOR_ASPECT = 1.0
GABOR_MAX_HALF = 31

_SIGMA = Normal(3.0, 2.0, 1e-4, 20.0, unit="px")


@primitive(returns=Kind.IMAGE, symbol="SPATIAL_FILTER")
def gaussian(image: Image, *, sigma: Annotated[float, _SIGMA]) -> np.ndarray:
    """Gaussian low-pass filter of standard deviation ``sigma`` pixels (kernel radius ~4 sigma)."""
    return cv2.GaussianBlur(image, (0, 0), sigma)


@primitive(returns=Kind.IMAGE, symbol="SPATIAL_FILTER")
def laplacian(image: Image) -> np.ndarray:
    """Laplacian high-pass filter, the 3x3 kernel [[0, 1, 0], [1, -4, 1], [0, 1, 0]]."""
    return cv2.filter2D(image, -1, LAPLACIAN_KERNEL)


@primitive(returns=Kind.IMAGE, symbol="SPATIAL_FILTER")
def threshold(image: Image, *, level: Annotated[float, Uniform(0.0, 255.0, unit="gray level")]) -> np.ndarray:
    """Binarisation: 255 where the pixel is above ``level``, else 0."""
    return cv2.threshold(image, level, 255.0, cv2.THRESH_BINARY)[1]


@functools.lru_cache(maxsize=256)
def gabor_kernel(orientation: float, wavelength: float, bandwidth: float) -> np.ndarray:
    """The real Gabor kernel of an orientation (deg), wavelength (px) and bandwidth (octaves).

    Cached: a program applies the same kernel to every frame.

    sigma = wavelength / pi * sqrt(ln 2 / 2) * (2^b + 1) / (2^b - 1).
    """
    sigma = wavelength / math.pi * math.sqrt(math.log(2) / 2) * (2**bandwidth + 1) / (2**bandwidth - 1)
    half = min(GABOR_MAX_HALF, max(1, math.ceil(3 * sigma)))
    kernel = cv2.getGaborKernel((2 * half + 1, 2 * half + 1), sigma, math.radians(orientation),
                                wavelength, GABOR_ASPECT, 0.0, ktype=cv2.CV_32F)
    kernel.setflags(write=False)  # shared through the cache
    return kernel


@primitive(returns=Kind.IMAGE, symbol="SPATIAL_FILTER")
def gabor(
    image: Image,
    *,
    orientation: Annotated[float, Uniform(0.0, 180.0, unit="deg")],
    wavelength: Annotated[float, Normal(5.0, 2.0, 2.1, 20.0, unit="px")],
    bandwidth: Annotated[float, Normal(1.0, 0.3, 0.5, 2.0, unit="octave")],
) -> np.ndarray:
    """Gabor filter: patterns of a given orientation and wavelength (real part, isotropic envelope)."""
    return cv2.filter2D(image, -1, gabor_kernel(orientation, wavelength, bandwidth))


@primitive(returns=Kind.IMAGE, symbol="SPATIAL_FILTER")
def diffOfGaussians(image: Image, *, sigma1: Annotated[float, _SIGMA],
                    sigma2: Annotated[float, _SIGMA]) -> np.ndarray:
    """Difference of Gaussians: G(sigma1) * image - G(sigma2) * image."""
    return cv2.subtract(cv2.GaussianBlur(image, (0, 0), sigma1), cv2.GaussianBlur(image, (0, 0), sigma2))


@primitive(returns=Kind.IMAGE, symbol="SPATIAL_FILTER")
def sobel(image: Image, *, orientation: Annotated[str, Choice(("H", "V"))]) -> np.ndarray:
    """Sobel filter, V: [[-1,0,1],[-2,0,2],[-1,0,1]] (vertical edges); H: its transpose (horizontal)."""
    return cv2.filter2D(image, -1, SOBEL_KERNELS[orientation])


def subsampled_size(width: int, height: int, coefficient: float) -> tuple[int, int]:
    """The size after subsampling: rounded, never under 1 pixel."""
    return max(1, round(width * coefficient)), max(1, round(height * coefficient))


@primitive(returns=Kind.IMAGE, symbol="SPATIAL_FILTER")
def subsampling(image: Image, *, coefficient: Annotated[float, Uniform(0.01, 1.0)]) -> np.ndarray:
    """Subsampling by a size coefficient (area averaging); the output is at least 1x1."""
    size = subsampled_size(image.shape[1], image.shape[0], coefficient)
    if size == (image.shape[1], image.shape[0]):
        return image
    return cv2.resize(image, size, interpolation=cv2.INTER_AREA)


_RADIUS = Uniform(1, 4, unit="px", integer=True)


@primitive(returns=Kind.IMAGE, symbol="SPATIAL_FILTER", extension=True)
def dilation(image: Image, *, radius: Annotated[int, _RADIUS]) -> np.ndarray:
    """Grey-level dilation (local maximum) over a (2 radius + 1) square; beyond the paper (sec. 6.1)."""
    return cv2.dilate(image, np.ones((2 * radius + 1, 2 * radius + 1), np.uint8))


@primitive(returns=Kind.IMAGE, symbol="SPATIAL_FILTER", extension=True)
def erosion(image: Image, *, radius: Annotated[int, _RADIUS]) -> np.ndarray:
    """Grey-level erosion (local minimum) over a (2 radius + 1) square; beyond the paper."""
    return cv2.erode(image, np.ones((2 * radius + 1, 2 * radius + 1), np.uint8))
