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


def periodic_noise_1d(
    rng: np.random.Generator, n: int, cells: tuple[int, ...], weights: tuple[float, ...]
) -> np.ndarray:
    """Fractal 1-D noise in [0, 1] of length n that wraps around: a skyline over the full circle of azimuths."""
    x = np.arange(n) + 0.5
    total = np.zeros(n)
    for cell_count, weight in zip(cells, weights, strict=True):
        knots = rng.random(cell_count)
        total += weight * np.interp(x * cell_count / n, np.arange(cell_count), knots, period=cell_count)
    total -= total.min()
    return (total / max(float(total.max()), 1e-6)).astype(np.float32)


def leaf_cells(rng: np.random.Generator, size: int, cells: int) -> tuple[np.ndarray, ...]:
    """A tileable jittered-grid Voronoi pattern of `cells` x `cells` leaves on a size x size texture.

    Returns three (size, size) float32 arrays: a random value per leaf (uniform in [0, 1]), the distance to the
    leaf's centre and the distance to its border (both in cell widths): the shapes from which leaf shading is
    built. Cell indices wrap modulo `cells`, so the texture tiles without seams like the value noise.
    """
    jitter = rng.random((cells, cells, 2))
    values = rng.random((cells, cells)).astype(np.float32)
    coords = (np.arange(size) + 0.5) * cells / size
    gy, gx = np.meshgrid(coords, coords, indexing="ij")
    iy, ix = np.floor(gy).astype(np.int64), np.floor(gx).astype(np.int64)
    best = np.full((size, size), np.inf)
    second = np.full((size, size), np.inf)
    value = np.zeros((size, size), np.float32)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            cy, cx = (iy + dy) % cells, (ix + dx) % cells
            d2 = (gy - (iy + dy + jitter[cy, cx, 0])) ** 2 + (gx - (ix + dx + jitter[cy, cx, 1])) ** 2
            closer = d2 < best
            second = np.where(closer, best, np.minimum(second, d2))
            value = np.where(closer, values[cy, cx], value)
            best = np.where(closer, d2, best)
    centre = np.sqrt(best)
    return value, centre.astype(np.float32), (np.sqrt(second) - centre).astype(np.float32)
