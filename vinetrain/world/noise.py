"""Tileable value-noise textures: the leaf clumps, grass patches and clouds of the world."""

from __future__ import annotations

import cv2
import numpy as np


def tileable_noise(
    rng: np.random.Generator, size: int, cells: tuple[int, ...], weights: tuple[float, ...]
) -> np.ndarray:
    """Fractal value noise in [0, 1] of shape (size, size), size a power of two, wrapping around at its edges.

    Each octave is a random grid of `cells` x `cells` values upsampled with cubic interpolation. Tiling the grid
    3 x 3 before upsampling and keeping the centre makes the interpolation see periodic neighbours, so sampling
    the texture with a modulo shows no seams.
    """
    if size & (size - 1):
        raise ValueError(f"texture size must be a power of two, got {size}")
    total = np.zeros((size, size), np.float32)
    for n, weight in zip(cells, weights, strict=True):
        grid = rng.random((n, n), dtype=np.float32)
        big = cv2.resize(np.tile(grid, (3, 3)), (3 * size, 3 * size), interpolation=cv2.INTER_CUBIC)
        total += weight * big[size : 2 * size, size : 2 * size]
    total -= total.min()
    return total / max(float(total.max()), 1e-6)


def sample(texture: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Nearest-texel lookup at texel coordinates (u along columns, v along rows), wrapping around.

    Textures are a power of two wide, so wrapping is a bit mask, which also wraps negative coordinates right.
    """
    wrap = texture.shape[0] - 1
    return texture[v.astype(np.int32) & wrap, u.astype(np.int32) & wrap]
