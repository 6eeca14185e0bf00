"""Rasterised areas against hand-computed ones, for every shape, and the pixel-centre rule."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vinetrain.annotations.raster import rasterise, reaches_outside
from vinetrain.annotations.via import Ellipse, Point, Polygon, Polyline, Region
from vinetrain.core.errors import VinetrainError


def region(shape) -> Region:
    return Region(shape, "test")


def rect(x, y, w, h) -> Polygon:
    return Polygon(np.array([[x, y], [x + w, y], [x + w, y + h], [x, y + h]], dtype=float))


def winding_reference(points: np.ndarray, width: int, height: int) -> np.ndarray:
    """Non-zero winding number at every pixel centre, by summing the angles the edges subtend."""
    ys, xs = np.mgrid[0:height, 0:width] + 0.5
    total = np.zeros((height, width))
    for (x0, y0), (x1, y1) in zip(points, np.roll(points, -1, axis=0), strict=True):
        ax, ay, bx, by = x0 - xs, y0 - ys, x1 - xs, y1 - ys
        total += np.arctan2(ax * by - ay * bx, ax * bx + ay * by)
    return np.abs(np.round(total / (2 * np.pi))) > 0


def test_rect_at_integer_coordinates_covers_exactly_w_times_h_pixels():
    mask = rasterise([region(rect(10, 20, 30, 7))], 100, 50)
    assert mask.sum() == 30 * 7
    assert mask[20:27, 10:40].all()  # exactly the pixels [10, 40) x [20, 27)


def test_one_pixel_rect_is_one_pixel():
    mask = rasterise([region(rect(5, 5, 1, 1))], 10, 10)
    assert mask.sum() == 1 and mask[5, 5]


@given(
    st.floats(0, 50), st.floats(0, 50), st.floats(0.6, 40), st.floats(0.6, 40),
)
@settings(max_examples=60, deadline=None)
def test_rect_pixel_count_is_between_floor_and_ceil_of_its_sides(x, y, w, h):
    count = rasterise([region(rect(x, y, w, h))], 100, 100).sum()
    assert math.floor(w) * math.floor(h) <= count <= math.ceil(w) * math.ceil(h)


def test_triangle_area_matches_shoelace():
    points = np.array([[10.0, 10.0], [110.0, 10.0], [10.0, 70.0]])  # legs 100 and 60: area 3000
    count = rasterise([region(Polygon(points))], 128, 128).sum()
    assert abs(count - 3000) <= 0.5 * (100 + 60 + math.hypot(100, 60))  # within half a pixel of the outline


@given(st.lists(st.tuples(st.floats(-5, 45), st.floats(-5, 35)), min_size=3, max_size=8))
@settings(max_examples=60, deadline=None)
def test_polygon_fill_is_the_nonzero_winding_rule_at_pixel_centres(vertices):
    points = np.array(vertices)
    mask = rasterise([region(Polygon(points))], 40, 30)
    reference = winding_reference(points, 40, 30)
    # A pixel centre lying on an edge may go either way: compare the others only.
    ys, xs = np.mgrid[0:30, 0:40] + 0.5
    on_edge = np.zeros((30, 40), bool)
    for a, b in zip(points, np.roll(points, -1, axis=0), strict=True):
        edge = b - a
        length2 = float(edge @ edge)
        t = np.clip(((xs - a[0]) * edge[0] + (ys - a[1]) * edge[1]) / length2, 0, 1) if length2 else 0.0
        on_edge |= np.hypot(xs - a[0] - t * edge[0], ys - a[1] - t * edge[1]) < 1e-6
    assert (mask != reference)[~on_edge].sum() <= 2


def test_overlapping_regions_are_united_not_cancelled():
    mask = rasterise([region(rect(0, 0, 20, 20)), region(rect(10, 10, 20, 20))], 40, 40)
    assert mask.sum() == 400 + 400 - 100


@pytest.mark.parametrize("radius", [5, 20, 40])
def test_circle_area_is_pi_r_squared(radius):
    count = rasterise([region(Ellipse(50.0, 50.0, radius, radius))], 100, 100).sum()
    assert count == pytest.approx(math.pi * radius**2, rel=0.03)


@pytest.mark.parametrize("theta", [0.0, 0.5, math.pi / 4, 2.0])
def test_ellipse_area_is_pi_rx_ry_at_any_angle(theta):
    count = rasterise([region(Ellipse(60.0, 50.0, 45, 15, theta))], 120, 100).sum()
    assert count == pytest.approx(math.pi * 45 * 15, rel=0.01)


def test_ellipse_theta_turns_the_x_axis_towards_y_down():
    # VIA's canvas rotates clockwise on screen: at theta = pi/4 the long axis runs top-left to bottom-right.
    mask = rasterise([region(Ellipse(50.0, 50.0, 40, 8, math.pi / 4))], 100, 100)
    assert mask[70, 70] and mask[30, 30]
    assert not mask[30, 70] and not mask[70, 30]


def test_polyline_area_is_length_times_width_plus_round_caps():
    line = Polyline(np.array([[20.0, 50.0], [100.0, 50.0], [180.0, 50.0]]))
    count = rasterise([region(line)], 200, 100, line_width=10).sum()
    assert count == pytest.approx(160 * 10 + math.pi * 5**2, rel=0.01)


def test_points_are_skipped_unless_given_a_radius():
    points = [region(Point(20.0, 20.0)), region(Point(60.0, 20.0))]
    assert rasterise(points, 80, 40).sum() == 0
    assert rasterise(points, 80, 40, point_radius=6).sum() == pytest.approx(2 * math.pi * 36, rel=0.05)


def test_shapes_reaching_outside_are_clipped():
    mask = rasterise([region(rect(-10, -10, 30, 30)), region(Ellipse(100.0, 25.0, 20, 20))], 100, 50)
    assert mask[:20, :20].all()
    assert mask[:, 80:].sum() == pytest.approx(math.pi * 400 / 2, rel=0.03)  # the half inside
    assert mask.sum() == 400 + mask[:, 80:].sum()


def test_reaches_outside_tolerates_half_a_pixel_on_the_border():
    assert not reaches_outside(Polygon(np.array([[-0.4, 0], [100.4, 0], [50, 50]])), 100, 50)
    assert reaches_outside(rect(-3, 0, 10, 10), 100, 50)
    assert reaches_outside(Ellipse(95.0, 25.0, 10, 10), 100, 50)
    assert not reaches_outside(Ellipse(50.0, 25.0, 10, 10), 100, 50)


def test_bad_sizes_are_refused():
    with pytest.raises(VinetrainError, match="line_width"):
        rasterise([], 10, 10, line_width=0)
    with pytest.raises(VinetrainError, match="size"):
        rasterise([], 0, 10)
