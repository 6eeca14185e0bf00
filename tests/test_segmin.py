"""SegMin and SegMinD (vinetrain.control.segmin): the steps against hand-computed values, then properties of the
controllers (symmetry, the sign of the turn, faults) and their choice through the settings."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vinetrain.control import SegMinController, SegMinDController, SPCConfig, SPCController
from vinetrain.control.run.pipeline import CONTROLLER_CLASSES, FramePipeline
from vinetrain.control.segmin import minimum_abscissa, nearness, side_columns, smooth, smoothing_window
from vinetrain.control.settings import SPCSettings
from vinetrain.control.spc import CONTROLLERS
from vinetrain.core.errors import VinetrainError

LAWS = (SegMinController, SegMinDController)


def v_mask(width: int, centre: int, height: int) -> np.ndarray:
    """Canopy hanging from the top of the image, |j - centre| + 1 pixels deep in column j: thinnest at centre."""
    depth_of_canopy = np.minimum(np.abs(np.arange(width) - centre) + 1, height)
    return np.arange(height)[:, None] < depth_of_canopy[None, :]


# ---------------------------------------------------------------------------------------------------------- steps


def test_smoothing_window_is_odd_and_a_fifth_of_the_width() -> None:
    assert smoothing_window(224) == 45
    assert smoothing_window(100) == 21
    assert smoothing_window(4) == 1


def test_side_columns_are_the_outer_fifths() -> None:
    assert side_columns(224, 0.2) == 45  # columns 0-44 and 179-223: index < 44.8 or > 178.2
    assert side_columns(10, 0.2) == 2
    assert side_columns(3, 0.2) == 1 and side_columns(2, 0.2) == 0  # never every column


def test_smooth_repeats_the_edges() -> None:
    # padded [0, 0, 0, 3, 0, 0, 0], sums of three
    assert smooth(np.array([0, 0, 3, 0, 0]), 3).tolist() == [0, 3, 3, 3, 0]
    # padded [4, 4, 1, 2, 2]
    assert smooth(np.array([4, 1, 2]), 3).tolist() == [9, 7, 5]


def test_minimum_abscissa_hand_values() -> None:
    h = np.array([5, 2, 2, 5, 5, 1, 1, 1, 5], dtype=float)
    assert minimum_abscissa(h, 0.0, 0.8) == 6.0  # the global minimum, columns 5-7, however far the reference
    # Two minima at 1 column from the reference 2: a tie keeps the reference.
    assert minimum_abscissa(np.array([0, 5, 5, 5, 0.0]), 2.0, 0.8) == 2.0
    # Otherwise the nearer one: extents [-0.5, 0.5] and [3.5, 4.5], reference 3 is 0.5 from the second.
    assert minimum_abscissa(np.array([0, 5, 5, 5, 0.0]), 3.0, 0.8) == 4.0
    # A minimum run of 5 of 6 columns is wider than 0.8 w = 4.8: a fault.
    assert minimum_abscissa(np.array([1, 1, 1, 1, 1, 2.0]), 2.0, 0.8) is None
    # Searched in columns 2-6 only: the minimum at 0 is left out, the run 4-5 is 2 of the 5 searched columns.
    h = np.array([0, 9, 9, 9, 1, 1, 9, 9, 0.0])
    assert minimum_abscissa(h, 4.0, 0.8, side=2) == 4.5
    assert minimum_abscissa(np.array([0, 3, 3, 3, 3, 3, 0.0]), 3.0, 0.8, side=1) is None  # flat where searched


def test_nearness_is_one_minus_depth_over_the_cut() -> None:
    depth = np.array([[1.0, 2.0], [4.0, 0.0]])  # cut at 0.5 * 4 = 2 m
    assert nearness(depth, 0.5).tolist() == [[0.5, 0.0], [0.0, 0.0]]
    assert nearness(np.zeros((2, 2)), 0.5).tolist() == [[1.0, 1.0], [1.0, 1.0]]  # no readings: no weighting


def test_segmind_prefers_far_canopy_where_segmin_counts_pixels() -> None:
    """Left half: 4 rows of canopy at 1 m; right half: 6 rows at 9 m; a reading at 20 m puts the cut at 10 m.

    SegMin counts 4 < 6 and steers left; SegMinD weighs 4 * 0.9 = 3.6 against 6 * 0.1 = 0.6 and steers right.
    With w = 40 the box has 9 columns and columns 8-31 are searched: the left minimum run is columns 8-15 (the
    box at 16 reaches column 20), centre 11.5; the right one 24-31, centre 27.5."""
    mask = np.zeros((10, 40), bool)
    depth = np.full((10, 40), 20.0)
    mask[:4, :20], depth[:4, :20] = True, 1.0
    mask[:6, 20:], depth[:6, 20:] = True, 9.0
    segmin = SegMinController(SPCConfig(fusion_window=1)).step(mask, depth)
    segmind = SegMinDController(SPCConfig(fusion_window=1)).step(mask, depth)
    assert (segmin.abscissa, segmind.abscissa) == (11.5, 27.5)
    assert segmin.w_z_raw > 0 > segmind.w_z_raw
    # Without depth SegMinD is SegMin.
    assert SegMinDController().step(mask).abscissa == 11.5


def test_a_pergola_frame_is_a_fault_for_spc_but_not_for_segmin() -> None:
    """The canopy covers the top of every column: SPC has no free column, SegMin finds the thinnest one."""
    mask = v_mask(224, 150, 60)
    assert SPCController().step(mask).fault
    command = SegMinController().step(mask)
    assert not command.fault and command.abscissa == 150.0 and command.w_z_raw < 0


# ----------------------------------------------------------------------------------------------------- properties


@settings(max_examples=60, deadline=None)
@given(law=st.sampled_from(LAWS), width=st.integers(24, 120), data=st.data())
def test_a_symmetric_frame_drives_straight(law, width: int, data) -> None:
    """A frame mirror-symmetric about the image centre gives x_c = (w - 1) / 2: w_z is the half-pixel bias of the
    control law's d = x_c - w/2 (w_max / w^2), i.e. 0 at any useful precision; or it is a fault."""
    height = data.draw(st.integers(2, 12))
    half = (width + 1) // 2
    left = np.array(data.draw(st.lists(st.lists(st.booleans(), min_size=half, max_size=half), min_size=height,
                                       max_size=height)))
    near = np.array(data.draw(st.lists(st.lists(st.sampled_from([0.0, 0.7, 1.5, 3.0, 8.0]), min_size=half,
                                                max_size=half), min_size=height, max_size=height)))
    mirror = np.concatenate([left, left[:, ::-1][:, width % 2:]], axis=1)
    depth = np.concatenate([near, near[:, ::-1][:, width % 2:]], axis=1)
    command = law().step(mirror, depth)
    if not command.fault:
        assert command.abscissa == (width - 1) / 2
        assert command.w_z_raw == pytest.approx(1.0 / width**2)


@settings(max_examples=60, deadline=None)
@given(law=st.sampled_from(LAWS), width=st.integers(24, 120), data=st.data())
def test_the_mirror_frame_gives_the_mirror_command(law, width: int, data) -> None:
    height = data.draw(st.integers(2, 10))
    mask = np.array(data.draw(st.lists(st.lists(st.booleans(), min_size=width, max_size=width), min_size=height,
                                       max_size=height)))
    depth = np.array(data.draw(st.lists(st.lists(st.sampled_from([0.0, 0.7, 1.5, 3.0, 8.0]), min_size=width,
                                                 max_size=width), min_size=height, max_size=height)))
    command, mirrored = law().step(mask, depth), law().step(mask[:, ::-1], depth[:, ::-1])
    assert command.fault == mirrored.fault
    if not command.fault:
        assert mirrored.abscissa == width - 1 - command.abscissa


@settings(max_examples=80, deadline=None)
@given(law=st.sampled_from(LAWS), width=st.integers(40, 224), data=st.data())
def test_the_turn_follows_the_thinnest_canopy(law, width: int, data) -> None:
    """The canopy thinnest at column c: c left of the centre turns left (w_z > 0, REP 103), right of it turns
    right; in the searched columns, away from the borders (where the box filter's repeated edge pulls it
    outwards), x_c = c."""
    centre = data.draw(st.integers(0, width - 1))
    command = law().step(v_mask(width, centre, width // 2 + 2))
    assert not command.fault
    if centre < width / 2:
        assert command.w_z_raw > 0
    elif centre > width / 2:
        assert command.w_z_raw < 0
    margin = max(smoothing_window(width) // 2, side_columns(width, SPCConfig().side_share))
    if margin < centre < width - 1 - margin:
        assert command.abscissa == centre


@settings(max_examples=40, deadline=None)
@given(law=st.sampled_from(LAWS), height=st.integers(1, 30), width=st.integers(1, 224),
       full=st.booleans(), frames=st.integers(1, 4))
def test_no_canopy_or_nothing_but_canopy_is_a_fault(law, height: int, width: int, full: bool, frames: int) -> None:
    """Nothing seen (or everything cut by depth) gives no histogram minimum worth steering to; a frame that is all
    canopy has a flat histogram, one minimum run as wide as the searched columns: both are faults, and "stop"
    stops."""
    controller = law(on_fault="stop")
    for _ in range(frames):
        command = controller.step(np.full((height, width), full))
    assert command.fault and (command.v_x, command.w_z) == (0.0, 0.0)
    # Canopy only beyond the depth cut is none at all.
    depth = np.full((height, width), 9.0)
    depth[0, 0] = 10.0  # cut at 5 m
    assert law().step(np.ones((height, width), bool), depth).fault


# ------------------------------------------------------------------------------------------------------ settings


def test_the_controller_setting_picks_the_law() -> None:
    assert set(CONTROLLER_CLASSES) == set(CONTROLLERS)
    for name, cls in CONTROLLER_CLASSES.items():
        config = SPCSettings(controller=name).spc()
        assert config.controller == name
        assert type(FramePipeline(None, config).controller) is cls
    assert type(FramePipeline(None).controller) is SPCController  # the default stays SPC
    with pytest.raises(VinetrainError, match="controller 'segmax'"):
        SPCConfig(controller="segmax")


def test_segmin_shares_the_ema_and_the_speed_limits() -> None:
    mask = v_mask(224, 56, 60)  # x_c = 56: d = -56, r = 1/4
    controller = SegMinController(SPCConfig(ema_alpha=0.5, v_max=2.0, w_max=0.4))
    first, second = controller.step(mask), controller.step(mask)
    assert (first.v_x_raw, first.w_z_raw) == pytest.approx((1.5, 0.1))
    assert (first.v_x, first.w_z) == pytest.approx((0.75, 0.05))
    assert (second.v_x, second.w_z) == pytest.approx((1.125, 0.075))
