"""The one overlay painter: masks tinted over an image, optionally with outlines (previews, evaluation, report)."""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

Colour = tuple[int, int, int]


def paint(image: np.ndarray, tints: Sequence[tuple[np.ndarray, Colour]] = (), strength: float = 0.5,
          outlines: Sequence[tuple[np.ndarray, Colour]] = ()) -> np.ndarray:
    """RGB uint8 copy of `image` with each boolean mask of `tints` blended towards its colour by `strength`, and
    the contour of each mask of `outlines` drawn over it (about 1 px per 400 px of image)."""
    shown = image.astype(np.float32)
    for mask, colour in tints:
        shown[mask] = (1.0 - strength) * shown[mask] + strength * np.asarray(colour, np.float32)
    shown = np.clip(np.rint(shown), 0, 255).astype(np.uint8)
    thickness = max(1, round(max(image.shape[:2]) / 400))
    for mask, colour in outlines:
        contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_LIST, cv2.CHAIN_APPROX_SIMPLE)
        cv2.drawContours(shown, contours, -1, colour, thickness)
    return shown
