"""A camera frame as the network takes it: RGB float32 in [0, 1], channels first, at the network's input size.

Training, evaluation, export parity, control, simulation and vegetation maps all prepare frames here, so the
network sees the same scaling and the same (area) resampling everywhere.
"""

from __future__ import annotations

import cv2
import numpy as np

from vinetrain.core.errors import VinetrainError


def to_unit_float(rgb: np.ndarray) -> np.ndarray:
    """H x W x 3 float32 in [0, 1] from an H x W x 3 uint8 RGB image (the form augmentation works on)."""
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise VinetrainError(f"expected an RGB frame H x W x 3, got shape {rgb.shape}")
    return rgb.astype(np.float32) / 255.0


def to_chw(rgb: np.ndarray) -> np.ndarray:
    """3 x H x W float32 in [0, 1] from an H x W x 3 uint8 RGB image."""
    return to_unit_float(rgb).transpose(2, 0, 1)


def resize_area(rgb: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """`rgb` at `size` (height, width) with area interpolation, as the data set is built."""
    height, width = size
    if rgb.shape[:2] == (height, width):
        return rgb
    return cv2.resize(rgb, (width, height), interpolation=cv2.INTER_AREA)


def to_network_input(rgb: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """1 x 3 x H x W float32 in [0, 1] from an RGB uint8 frame of any size."""
    return to_chw(resize_area(rgb, size))[None]
