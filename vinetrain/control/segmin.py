"""SegMin and SegMinD (after Navone et al. 2023, 2024): steer to the column where the near canopy is thinnest.

SPC needs columns without any canopy; under a pergola or between orchard crowns the canopy closes over the
corridor and there are none. These laws keep SPC's temporal fusion, depth cut, control law and EMA
(`FusedController`) and replace the free-cluster search (docs/controller.md, "SegMin and SegMinD"):

    histogram h_j of the control mask's columns (SegMin: canopy pixels; SegMinD: each weighted by its nearness
    1 - depth / cut, so near leaves count more than those just inside the cut)
    -> box filter over an odd window of SMOOTHING_SHARE of the width (edge columns repeated)
    -> the columns within a hair of the minimum, as runs, searched in the middle of the frame only: not in the
       outer side_share of the width on either side (SPC's first-frame rule, here on every frame)
    -> the run nearest the previous abscissa (on the first frame, the image centre); its centre is x_c.

The side bands are left out because a low camera looks under the canopy there: the near leaves rise above the
frame's top and the rays pass under them, through the trunks, to canopy beyond the depth cut, so the border
columns look thin without being a corridor (measured on the pergola: searching every column, the minimum was at a
border and the robot left the row). The corridor's vanishing point stays in the middle 60% of the frame while the
robot follows a row.

A tie between two runs equally near the reference (only a mask symmetric about it has one) keeps the reference,
so a mirror image of a frame always gives the mirror abscissa. A frame whose control mask holds no canopy, or whose
chosen run is wider than max_corridor_share of the searched columns (a flat histogram, e.g. a frame all canopy:
no thinnest place to steer to), is a fault.
"""

from __future__ import annotations

import numpy as np

from vinetrain.control.spc import (
    FusedController,
    cluster_centre,
    column_sums,
    depth_limit,
    free_clusters,
    too_wide,
)

# 45 columns at w = 224: wider than leaf holes, posts and trunks; measured on the closed loop (docs/controller.md).
SMOOTHING_SHARE = 0.2
# Columns within this share of the histogram's peak above its minimum count as the minimum (float rounding).
TIE_SHARE = 1e-9


def smoothing_window(width: int) -> int:
    """Odd box length, so that the filter is centred: 45 at w = 224."""
    return 2 * round(SMOOTHING_SHARE * width / 2) + 1


def smooth(histogram: np.ndarray, window: int) -> np.ndarray:
    """Moving sum over `window` (odd) columns, the border columns repeated beyond the edges."""
    half = window // 2
    padded = np.pad(np.asarray(histogram, dtype=np.float64), half, mode="edge")
    return np.convolve(padded, np.ones(window), mode="valid")


def side_columns(width: int, side_share: float) -> int:
    """Columns left out on each side: those with an index < side_share w, or > (1 - side_share) w - 1 (the mirror
    images of the first), never all of them."""
    return min(int(np.ceil(side_share * width)), (width - 1) // 2)


def nearness(depth: np.ndarray, depth_factor: float) -> np.ndarray:
    """SegMinD's weight per pixel: 1 - depth / cut, 1 at the camera and 0 at the depth cut (0 where cut, no data
    or none at all: those pixels are not in the control mask anyway, except for a frame without depth readings,
    where every pixel weighs 1)."""
    depth = np.asarray(depth, dtype=np.float64)
    limit = depth_limit(depth, depth_factor)
    if limit is None:
        return np.ones(depth.shape)
    with np.errstate(invalid="ignore"):
        return np.where((depth > 0) & (depth < limit), 1.0 - depth / limit, 0.0)


def minimum_abscissa(histogram: np.ndarray, reference: float, max_share: float, side: int = 0) -> float | None:
    """Centre of the run of minimal columns of a smoothed histogram nearest `reference`, searched in the columns
    [side, w - side); None when that run is wider than max_share of the searched columns (a flat histogram: no
    thinnest place)."""
    h = np.asarray(histogram, dtype=np.float64)
    searched = h[side : h.size - side]
    lowest = np.zeros(h.size, bool)
    lowest[side : h.size - side] = searched <= searched.min() + TIE_SHARE * searched.max()
    runs = free_clusters(np.where(lowest, 0, 1), 1)  # runs of minimal columns, as SPC's runs of free columns
    # Distance from the reference to each run's pixel extent [start - 0.5, stop - 0.5]; 0 inside.
    distance = np.maximum(np.maximum(runs[:, 0] - 0.5 - reference, reference - (runs[:, 1] - 0.5)), 0.0)
    nearest = np.flatnonzero(distance <= distance.min() + 1e-9)
    if len(nearest) > 1:
        return reference
    run = runs[nearest[0]]
    return None if too_wide(run, searched.size, max_share) else cluster_centre(run)


class SegMinController(FusedController):
    """SegMin: the minimum of the smoothed column histogram of the fused, depth-cut mask."""

    def weights(self, depth: np.ndarray | None) -> np.ndarray | None:
        return None

    def corridor(self, x_ctrl: np.ndarray, depth: np.ndarray | None) -> float | None:
        width = x_ctrl.shape[1]
        weights = self.weights(depth)
        histogram = column_sums(x_ctrl) if weights is None else np.where(x_ctrl, weights, 0.0).sum(axis=0)
        reference = (width - 1) / 2 if self.previous_abscissa is None else self.previous_abscissa
        return minimum_abscissa(smooth(histogram, smoothing_window(width)), reference,
                                self.config.max_corridor_share, side_columns(width, self.config.side_share))


class SegMinDController(SegMinController):
    """SegMinD: as SegMin, each canopy pixel weighted by its nearness (without depth, SegMin itself)."""

    def weights(self, depth: np.ndarray | None) -> np.ndarray | None:
        return None if depth is None else nearness(depth, self.config.depth_factor)
