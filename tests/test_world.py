"""The synthetic vineyard: geometry, camera model, depth/mask consistency and the corridor's position."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from vinetrain.core import paper
from vinetrain.core.errors import VinetrainError
from vinetrain.world import Camera, Pose, make_world, render
from vinetrain.world.geometry import make_layout

SIZE = (224, 224)


@pytest.fixture(scope="module")
def world():
    return make_world("grugliasco", seed=3)


def corridor_centre(mask: np.ndarray, depth: np.ndarray) -> float:
    """Centre column of the widest run of columns free of near canopy (depth cut as in the SPC controller)."""
    near = mask & (depth > 0) & (depth < paper.DEPTH_FACTOR * depth.max())
    free = near.sum(axis=0) == 0
    best, best_len, start = None, 0, None
    for x, is_free in enumerate(np.append(free, False)):
        if is_free and start is None:
            start = x
        elif not is_free and start is not None:
            if x - start > best_len:
                best, best_len = (start + x - 1) / 2, x - start
            start = None
    assert best is not None, "no free corridor at all"
    return best


def level_pose(world, yaw_deg: float = 0.0, offset: float = 0.0, a: float = 30.0) -> Pose:
    return world.layout.pose_on_midline(a, offset=offset, yaw_offset=math.radians(yaw_deg))


def test_outputs_have_documented_types(world):
    rgb, depth, mask = render(world, level_pose(world), SIZE)
    assert rgb.shape == (224, 224, 3) and rgb.dtype == np.uint8
    assert depth.shape == (224, 224) and depth.dtype == np.float32
    assert mask.shape == (224, 224) and mask.dtype == bool
    assert 0.05 < mask.mean() < 0.6
    # Sky has no depth; nothing is reported beyond the camera's range.
    assert depth[0, 112] == 0.0
    assert depth.max() <= paper.DEPTH_MAX_RANGE_M


def test_canopy_pixels_lie_on_the_rows(world):
    """Back-project every canopy pixel with its depth: it must sit within a canopy's thickness of a row line."""
    pose = level_pose(world)
    rgb, depth, mask = render(world, pose, SIZE)
    k = world.camera.intrinsics(*SIZE)
    v, u = np.nonzero(mask & (depth > 0))
    right = (u + 0.5 - k[0, 2]) / k[0, 0] * depth[v, u]
    lateral = pose.y - right  # yaw 0: the camera's right is -y
    gap = np.abs(lateral[:, None] - world.layout.row_offsets[None, :]).min(axis=1)
    max_half_thickness = world.appearance.canopy_thickness[1] / 2
    assert len(gap) > 1000
    assert np.quantile(gap, 0.99) <= max_half_thickness + 0.05


def test_ground_depth_follows_the_pinhole_model(world):
    """On flat ground a level camera at height h sees z-depth h * fy / (v - cy) below the horizon."""
    _, depth, mask = render(world, level_pose(world), SIZE)
    k = world.camera.intrinsics(*SIZE)
    v = np.arange(150, 224)
    expected = world.camera.height * k[1, 1] / (v + 0.5 - k[1, 2])
    column = depth[150:, 112]
    assert not mask[150:, 112].any()
    np.testing.assert_allclose(column, expected, rtol=1e-4)


def test_tilted_camera_ground_depth():
    """The homography path: with a 10 degree downward tilt, ground z-depth is h / (yc cos t + sin t)."""
    tilt = 10.0
    world = make_world("grugliasco", seed=3, camera=Camera(tilt_deg=tilt))
    _, depth, mask = render(world, world.layout.pose_on_midline(30.0), SIZE)
    k = world.camera.intrinsics(*SIZE)
    v = np.arange(120, 224)
    yc = (v + 0.5 - k[1, 2]) / k[1, 1]
    t = math.radians(tilt)
    expected = world.camera.height / (yc * math.cos(t) + math.sin(t))
    np.testing.assert_allclose(depth[120:, 112], expected, rtol=0.03)


def test_centred_pose_leaves_corridor_at_centre(world):
    rgb, depth, mask = render(world, level_pose(world), SIZE)
    assert abs(corridor_centre(mask, depth) - 112) < 15


@pytest.mark.parametrize(("orientation", "yaw_sign"), [("left", -1), ("right", 1)])
def test_side_orientations_shift_corridor_like_table_ii(world, orientation, yaw_sign):
    rgb, depth, mask = render(world, level_pose(world, yaw_deg=23.5 * yaw_sign), SIZE)
    centre = corridor_centre(mask, depth)
    assert abs(centre - paper.TABLE2_ABSCISSA[orientation]) < 30


@pytest.mark.parametrize("radius", [18.0, -18.0])
def test_curved_rows_bend_the_corridor(radius):
    straight = make_world("grugliasco", seed=3)
    curved = make_world("grugliasco", seed=3, curve_radius=radius)
    x_straight = corridor_centre(*render(straight, level_pose(straight), SIZE)[2:0:-1])
    x_curved = corridor_centre(*render(curved, level_pose(curved), SIZE)[2:0:-1])
    # Rows bending left (radius > 0) move the free corridor to the left of the image, and vice versa.
    assert (x_curved - x_straight) * np.sign(radius) < -8


def test_render_is_deterministic(world):
    pose = Pose(3.0, 0.1, 0.05, pitch=0.01, roll=-0.02)
    first = render(world, pose, SIZE, rng=np.random.default_rng(7))
    second = render(world, pose, SIZE, rng=np.random.default_rng(7))
    for a, b in zip(first, second, strict=True):
        np.testing.assert_array_equal(a, b)
    noise_free = render(world, pose, SIZE)
    assert not np.array_equal(first[0], noise_free[0])
    np.testing.assert_array_equal(first[2], noise_free[2])


def test_sites_differ_and_random_sites_follow_the_seed():
    a1, a2, b = make_world("x", seed=1), make_world("x", seed=1), make_world("x", seed=2)
    assert a1.appearance == a2.appearance
    assert a1.appearance != b.appearance
    assert make_world("grugliasco").appearance != make_world("baone").appearance
    spacing = [make_world(f"site{i}", seed=0).layout.spacing for i in range(10)]
    assert all(paper.ROW_SPACING_M[0] <= s <= paper.ROW_SPACING_M[1] for s in spacing)


def test_plant_spacing_within_paper_range(world):
    plants = world.layout.plants
    for row in range(world.layout.n_rows):
        steps = np.diff(plants.a[plants.row == row])
        assert steps.min() >= paper.PLANT_SPACING_M[0] - 1e-9
        assert steps.max() <= paper.PLANT_SPACING_M[1] + 1e-9


@settings(max_examples=60, deadline=None)
@given(
    radius=st.one_of(st.none(), st.floats(20, 500), st.floats(-500, -20)),
    a=st.floats(-10, 100),
    across=st.floats(-8, 8),
)
def test_row_coordinates_round_trip(radius, a, across):
    # A curved row is a circle: positions more than half a turn along it are the same points again.
    assume(radius is None or abs(a) < 0.95 * math.pi * abs(radius))
    layout = make_layout(
        np.random.default_rng(0),
        1.8,
        (0.7, 1.0),
        (0.5, 0.7),
        (1.5, 1.8),
        (0.3, 0.5),
        (0.6, 0.8),
        0.1,
        0.0,
        n_rows=6,
        length=20.0,
        curve_radius=radius,
    )
    x, y = layout.to_world(a, across)
    a2, l2 = layout.to_rows(x, y)
    assert a2 == pytest.approx(a, abs=1e-6)
    assert l2 == pytest.approx(across, abs=1e-6)


def test_curve_tighter_than_the_vineyard_is_refused():
    with pytest.raises(VinetrainError, match="too tight"):
        make_world("grugliasco", curve_radius=5.0)
