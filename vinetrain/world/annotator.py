"""What a person annotating quickly in VIA would draw around the true canopy: a few coarse polygons.

The polygons outline whole canopy bands, so they also cover sky seen through the leaves, gaps between plants
and soil below the canopy: the imprecision that GMM refinement has to remove.
"""

from __future__ import annotations

import cv2
import numpy as np

CLOSE_SHARE = 0.06  # closing kernel, share of the image width: bridges plant gaps and leaf holes
GROW_SHARE = 0.025  # outward margin of a hurried outline
SIMPLIFY_SHARE = 0.015  # polygon simplification tolerance: a click every few tens of pixels
MIN_AREA_SHARE = 0.002  # canopy specks smaller than this are not worth a polygon


def _odd(n: float) -> int:
    return max(3, int(round(n)) | 1)


def outline(mask: np.ndarray) -> np.ndarray:
    """What a hurried outline of a true mask's canopy bands covers (bool): the bands with the gaps between their
    leaves and plants bridged and a margin around them."""
    width = mask.shape[1]
    close = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (_odd(CLOSE_SHARE * width),) * 2)
    grow = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (_odd(GROW_SHARE * width),) * 2)
    blob = cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_CLOSE, close)
    return cv2.dilate(blob, grow).astype(bool)


def rough_polygons(mask: np.ndarray) -> list[np.ndarray]:
    """Coarse outlines (each (N, 2) int32 x, y) of the canopy bands of a true mask."""
    height, width = mask.shape
    contours, _ = cv2.findContours(outline(mask).astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    polygons = []
    for contour in contours:
        if cv2.contourArea(contour) < MIN_AREA_SHARE * width * height:
            continue
        simplified = cv2.approxPolyDP(contour, SIMPLIFY_SHARE * width, closed=True).reshape(-1, 2)
        if len(simplified) >= 3:
            polygons.append(simplified.astype(np.int32))
    return polygons
