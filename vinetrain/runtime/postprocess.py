"""The network's output back at a frame's own size: the probabilities resized, then thresholded.

Resizing the probabilities before the threshold (not the thresholded mask) keeps the canopy's outline smooth at
any frame size; `predict` writes these masks and `evaluate` on a folder scores them, so the two agree.
"""

from __future__ import annotations

import cv2
import numpy as np


def full_size_mask(probabilities: np.ndarray, size: tuple[int, int], threshold: float) -> np.ndarray:
    """H x W bool at `size` (height, width) from the network's h x w probabilities: bilinear, then > threshold."""
    height, width = size
    probabilities = np.asarray(probabilities, dtype=np.float32)
    if probabilities.shape != (height, width):
        probabilities = cv2.resize(probabilities, (width, height), interpolation=cv2.INTER_LINEAR)
    return probabilities > threshold
