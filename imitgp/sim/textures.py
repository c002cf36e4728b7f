"""Seeded procedural textures of the built-in world (uint8 gray levels).

Surface textures (walls, box faces) are ``SIZE x SIZE`` images covering the whole
surface height and repeating horizontally every surface height; floor textures cover
the world at ``floor_texel_m`` per texel. Surfaces are piecewise flat (bricks, books,
tiles) with little fine noise: noise would make recorded frames compress poorly
(a sample dataset must stay under 10 MB). Every generator takes a
``numpy.random.Generator`` and nothing else random, so a world's seed fixes every
pixel. Textures are kept smooth enough that rendered frames compress well.
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["SIZE", "floor_texture", "surface_texture"]

SIZE = 256


def _smooth_noise(rng: np.random.Generator, shape: tuple[int, int], scale: float,
                  amp: float) -> np.ndarray:
    """Zero-mean gaussian-blurred noise of standard deviation about ``amp``."""
    noise = rng.standard_normal(shape).astype(np.float32)
    if scale > 0:
        noise = cv2.GaussianBlur(noise, (0, 0), scale)
        noise /= max(float(noise.std()), 1e-6)
    return noise * amp


def _finish(img: np.ndarray) -> np.ndarray:
    return np.clip(img, 0, 255).astype(np.uint8)


def _brick(rng: np.random.Generator) -> np.ndarray:
    img = np.full((SIZE, SIZE), 95.0, np.float32)          # mortar
    bh, bw = 12, 34
    for row in range(0, SIZE, bh):
        offset = (row // bh % 2) * (bw // 2)
        for col in range(-offset, SIZE, bw):
            shade = rng.normal(140.0, 14.0)
            img[row + 1:row + bh, max(col + 1, 0):min(col + bw, SIZE)] = shade
    return _finish(cv2.GaussianBlur(img, (0, 0), 0.6))


def _bookshelf(rng: np.random.Generator) -> np.ndarray:
    img = np.full((SIZE, SIZE), 70.0, np.float32)          # wooden frame
    shelves = 4
    pitch = SIZE // shelves
    for k in range(shelves):
        top, bottom = k * pitch + 8, (k + 1) * pitch - 2
        img[top:bottom, 6:SIZE - 6] = 35.0                  # shadowed back
        col = 8
        while col < SIZE - 10:
            width = int(rng.integers(7, 16))
            height = int(rng.integers((bottom - top) * 6 // 10, bottom - top - 1))
            img[bottom - height:bottom, col:min(col + width - 1, SIZE - 8)] = rng.uniform(60, 230)
            col += width
    return _finish(cv2.GaussianBlur(img, (0, 0), 0.6))


def _plain(rng: np.random.Generator) -> np.ndarray:
    return _finish(np.full((SIZE, SIZE), 150.0, np.float32))


def _noise(rng: np.random.Generator) -> np.ndarray:
    img = 128.0 + _smooth_noise(rng, (SIZE, SIZE), 6.0, 45.0)
    return _finish(img)


def _plaster(rng: np.random.Generator) -> np.ndarray:
    img = np.full((SIZE, SIZE), 185.0, np.float32)
    skirting = SIZE // 24                                   # about 10 cm on a 2.4 m wall
    img[SIZE - skirting:, :] = 60.0
    img[SIZE // 2 - 2:SIZE // 2 + 1, :] -= 25.0             # a rail at mid height
    return _finish(cv2.GaussianBlur(img, (0, 0), 0.6))


def _wood(rng: np.random.Generator) -> np.ndarray:
    x = np.arange(SIZE, dtype=np.float32)[None, :]
    grain = np.sin(x * 0.35 + _smooth_noise(rng, (SIZE, SIZE), 12.0, 3.0)) * 12.0
    return _finish(120.0 + grain)


def _door(rng: np.random.Generator) -> np.ndarray:
    img = _wood(rng).astype(np.float32)
    img[:, :12] = img[:, -12:] = 60.0
    return _finish(img)


_SURFACES = {
    "brick": _brick, "bookshelf": _bookshelf, "plain": _plain, "noise": _noise,
    "plaster": _plaster, "wood": _wood, "door": _door,
}


def surface_texture(kind: str, rng: np.random.Generator) -> np.ndarray:
    """A ``SIZE x SIZE`` uint8 surface texture; row 0 is the top of the surface."""
    return _SURFACES[kind](rng)


def floor_texture(kind: str, shape: tuple[int, int], texel_m: float,
                  rng: np.random.Generator) -> np.ndarray:
    """A floor texture of ``shape`` (rows = y, cols = x) at ``texel_m`` per texel."""
    rows, cols = shape
    yy, xx = np.mgrid[0:rows, 0:cols].astype(np.float32) * texel_m
    if kind == "tiles":
        size = 0.4
        ix, iy = np.floor(xx / size).astype(np.int64), np.floor(yy / size).astype(np.int64)
        shades = rng.normal(0.0, 10.0, size=(iy.max() + 1, ix.max() + 1)).astype(np.float32)
        img = 150.0 + 28.0 * ((ix + iy) % 2) + shades[iy, ix]
        grout = (np.minimum(xx % size, yy % size) < 0.012)
        img[grout] = 90.0
    elif kind == "carpet":
        img = 110.0 + _smooth_noise(rng, shape, 8.0, 10.0)
    else:  # lino: large pale squares, faint speckle
        size = 0.6
        ix, iy = np.floor(xx / size).astype(np.int64), np.floor(yy / size).astype(np.int64)
        img = 140.0 + 10.0 * ((ix + iy) % 2)
        seam = (np.minimum(xx % size, yy % size) < 0.008)
        img[seam] = 110.0
    return _finish(cv2.GaussianBlur(img.astype(np.float32), (0, 0), 0.7))
