"""Turn VIA regions into a boolean mask of the image's size.

A pixel belongs to a shape when its centre does: pixel (i, j) covers [i, i + 1) x [j, j + 1) in VIA's coordinates,
so a w x h rectangle at integer coordinates covers exactly w * h pixels and a polygon's pixel count approaches
its shoelace area. Shapes reaching outside the image are clipped to it.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from vinetrain.annotations.via import Bitmap, Ellipse, Point, Polygon, Polyline, Region, Shape
from vinetrain.core.errors import VinetrainError


def rasterise(
    regions: Iterable[Region],
    width: int,
    height: int,
    line_width: float = 10.0,
    point_radius: float | None = None,
) -> np.ndarray:
    """Union of the regions' shapes as an (height, width) bool mask.

    Polylines and lines are drawn `line_width` pixels wide; points become discs of `point_radius`, and are
    skipped when it is None, since a point marks a location, not an area.
    """
    if width < 1 or height < 1:
        raise VinetrainError(f"image size must be positive, got {width}x{height}")
    if line_width <= 0:
        raise VinetrainError(f"line_width must be positive, got {line_width}")
    if point_radius is not None and point_radius <= 0:
        raise VinetrainError(f"point_radius must be positive, got {point_radius}")
    mask = np.zeros((height, width), dtype=np.uint8)
    for region in regions:
        _draw(mask, region.shape, line_width, point_radius)
    return mask.astype(bool)


def _draw(mask: np.ndarray, shape: Shape, line_width: float, point_radius: float | None) -> None:
    if isinstance(shape, Polygon):
        _fill_polygon(mask, shape.points)
    elif isinstance(shape, Polyline):
        _stroke(mask, shape.points, line_width / 2.0)
    elif isinstance(shape, Ellipse):
        _fill_ellipse(mask, shape)
    elif isinstance(shape, Point):
        if point_radius is not None:
            _fill_ellipse(mask, Ellipse(shape.x, shape.y, point_radius, point_radius))
    elif isinstance(shape, Bitmap):
        _paste(mask, shape)
    else:
        raise TypeError(f"not a shape: {shape!r}")


def _fill_polygon(mask: np.ndarray, points: np.ndarray) -> None:
    """Exact pixel-centre fill with the non-zero winding rule (how VIA's canvas fills a polygon).

    Each edge adds +1 or -1 (its direction) at the first pixel centre right of where it crosses each pixel row's
    centre line; a running sum along the row is then the winding number. OpenCV's fillPoly is not used because
    it includes the boundary pixels, which inflates small shapes (a 1 x 1 rectangle would cover 4 pixels).
    """
    height, width = mask.shape
    x0, y0 = points[:, 0], points[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    # Rows j whose centre j + 0.5 lies in [min(y0, y1), max(y0, y1)): half-open, so a vertex counts once.
    first = np.clip(np.ceil(np.minimum(y0, y1) - 0.5), 0, height).astype(np.int64)
    stop = np.clip(np.ceil(np.maximum(y0, y1) - 0.5), 0, height).astype(np.int64)
    counts = stop - first
    if counts.sum() == 0:
        return
    edge = np.repeat(np.arange(len(points)), counts)
    rows = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts) + first[edge]
    t = (rows + 0.5 - y0[edge]) / (y1[edge] - y0[edge])
    crossing = x0[edge] + t * (x1[edge] - x0[edge])
    cols = np.clip(np.ceil(crossing - 0.5), 0, width).astype(np.int64)
    top, bottom = rows.min(), rows.max() + 1
    steps = np.zeros((bottom - top, width + 1), dtype=np.int32)
    np.add.at(steps, (rows - top, cols), np.where(y1[edge] > y0[edge], 1, -1))
    mask[top:bottom] |= (np.cumsum(steps[:, :width], axis=1) != 0).astype(np.uint8)


def _stroke(mask: np.ndarray, points: np.ndarray, half_width: float) -> None:
    """A polyline drawn with round joins and caps: a rectangle per segment and a disc per vertex."""
    for start, end in zip(points[:-1], points[1:], strict=True):
        direction = end - start
        length = float(np.hypot(*direction))
        if length > 0:
            normal = np.array([-direction[1], direction[0]]) / length * half_width
            _fill_polygon(mask, np.array([start + normal, end + normal, end - normal, start - normal]))
    for x, y in points:
        _fill_ellipse(mask, Ellipse(float(x), float(y), half_width, half_width))


def _fill_ellipse(mask: np.ndarray, e: Ellipse) -> None:
    """Exact pixel-centre test within the bounding box (OpenCV draws ellipses as coarse polygons)."""
    cos, sin = np.cos(e.theta), np.sin(e.theta)
    half_w = np.hypot(e.rx * cos, e.ry * sin)
    half_h = np.hypot(e.rx * sin, e.ry * cos)
    height, width = mask.shape
    x0, x1 = max(0, int(np.floor(e.cx - half_w))), min(width, int(np.ceil(e.cx + half_w)) + 1)
    y0, y1 = max(0, int(np.floor(e.cy - half_h))), min(height, int(np.ceil(e.cy + half_h)) + 1)
    if x0 >= x1 or y0 >= y1:
        return
    dx = (np.arange(x0, x1) + 0.5 - e.cx)[None, :]
    dy = (np.arange(y0, y1) + 0.5 - e.cy)[:, None]
    u = (dx * cos + dy * sin) / e.rx
    v = (-dx * sin + dy * cos) / e.ry
    mask[y0:y1, x0:x1] |= (u * u + v * v <= 1.0).astype(np.uint8)


def _paste(mask: np.ndarray, bitmap: Bitmap) -> None:
    height, width = mask.shape
    rows, cols = bitmap.mask.shape
    y0, x0 = max(bitmap.y, 0), max(bitmap.x, 0)
    y1, x1 = min(bitmap.y + rows, height), min(bitmap.x + cols, width)
    if y0 < y1 and x0 < x1:
        mask[y0:y1, x0:x1] |= bitmap.mask[y0 - bitmap.y : y1 - bitmap.y, x0 - bitmap.x : x1 - bitmap.x]


def polygon_with_holes(exterior: np.ndarray, holes: Iterable[np.ndarray]) -> Bitmap:
    """A polygon less its holes (Supervisely's interiors), as a Bitmap over the exterior's bounding box: the union
    of regions that annotate-refine rasterises could not take a hole away otherwise."""
    x0, y0 = (int(np.floor(v)) for v in exterior.min(axis=0))
    x1, y1 = (int(np.ceil(v)) + 1 for v in exterior.max(axis=0))
    offset = np.array([x0, y0], dtype=np.float64)
    filled = np.zeros((y1 - y0, x1 - x0), np.uint8)
    _fill_polygon(filled, exterior - offset)
    for hole in holes:
        cut = np.zeros_like(filled)
        _fill_polygon(cut, np.asarray(hole, dtype=np.float64) - offset)
        filled &= 1 - cut
    return Bitmap(filled.astype(bool), x0, y0)


def bounds(shape: Shape) -> tuple[float, float, float, float]:
    """(x min, y min, x max, y max) of the shape's outline, before any clipping."""
    if isinstance(shape, Bitmap):
        rows, cols = shape.mask.shape
        return float(shape.x), float(shape.y), float(shape.x + cols), float(shape.y + rows)
    if isinstance(shape, Polygon | Polyline):
        (x0, y0), (x1, y1) = shape.points.min(axis=0), shape.points.max(axis=0)
        return float(x0), float(y0), float(x1), float(y1)
    if isinstance(shape, Ellipse):
        cos, sin = np.cos(shape.theta), np.sin(shape.theta)
        half_w = float(np.hypot(shape.rx * cos, shape.ry * sin))
        half_h = float(np.hypot(shape.rx * sin, shape.ry * cos))
        return shape.cx - half_w, shape.cy - half_h, shape.cx + half_w, shape.cy + half_h
    return shape.x, shape.y, shape.x, shape.y


def reaches_outside(shape: Shape, width: int, height: int, tolerance: float = 0.5) -> bool:
    """Whether the shape extends beyond the image by more than `tolerance` pixels (so clipping changes it).

    The tolerance forgives the half-pixel overshoot of vertices clicked on the image border.
    """
    x0, y0, x1, y1 = bounds(shape)
    return x0 < -tolerance or y0 < -tolerance or x1 > width + tolerance or y1 > height + tolerance


def lies_outside(shape: Shape, width: int, height: int, tolerance: float = 0.5) -> bool:
    """Whether the shape lies wholly outside the image (beyond `tolerance` pixels), so it covers no pixel of it."""
    x0, y0, x1, y1 = bounds(shape)
    return x1 < -tolerance or y1 < -tolerance or x0 > width + tolerance or y0 > height + tolerance
