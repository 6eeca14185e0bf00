"""The SPC controller (vinetrain.control): each step against hand-computed values, then the controller's state."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vinetrain.control import (
    Command,
    SPCConfig,
    SPCController,
    choose_cluster,
    cluster_centre,
    column_sums,
    control_law,
    control_mask,
    denoise_rows,
    depth_cut,
    free_clusters,
    fuse,
    too_wide,
)
from vinetrain.core.errors import VinetrainError

W = 224


def corridor_mask(free: tuple[int, int], width: int = W, height: int = 8) -> np.ndarray:
    """Vines everywhere except the columns [start, stop)."""
    mask = np.ones((height, width), dtype=bool)
    mask[:, free[0] : free[1]] = False
    return mask


# ----------------------------------------------------------------------------------------------------------- law


@pytest.mark.parametrize(
    ("x_c", "v_x", "w_z"),
    [
        (56, 0.75, 0.25),  # d = -56, d^2 / 112^2 = 0.25
        (168, 0.75, -0.25),
        (112, 1.0, 0.0),
        (0, 0.0, 1.0),
        (224, 0.0, -1.0),
        (84, 0.9375, 0.0625),  # d = -28, (28/112)^2 = 1/16
    ],
)
def test_control_law_hand_values(x_c: float, v_x: float, w_z: float) -> None:
    assert control_law(x_c, W) == pytest.approx((v_x, w_z), abs=1e-12)


def test_control_law_scales_with_limits_and_rejects_outside_abscissa() -> None:
    assert control_law(56, W, v_max=2.0, w_max=0.5) == pytest.approx((1.5, 0.125))
    assert math.copysign(1.0, control_law(112, W)[1]) == 1.0  # no -0.0 at the centre
    with pytest.raises(VinetrainError, match="abscissa 225"):
        control_law(225, W)


def test_free_space_on_the_left_turns_left() -> None:
    mask = np.zeros((W, W), dtype=bool)
    mask[:, 120:] = True  # vines on the right, free columns 0..119
    cmd = SPCController().step(mask)
    assert cmd.abscissa == 59.5
    assert cmd.w_z_raw == pytest.approx((52.5 / 112) ** 2)  # d = -52.5
    assert cmd.w_z_raw > 0 and cmd.w_z > 0
    mirrored = SPCController().step(mask[:, ::-1])
    assert mirrored.abscissa == 163.5 and mirrored.w_z_raw == pytest.approx(-((51.5 / 112) ** 2))


def test_cluster_centre_is_the_mean_column_index() -> None:
    assert cluster_centre((0, W)) == 111.5  # a free frame: Table II's centre class is at 111.15
    assert cluster_centre(np.array([10, 14])) == 11.5


# ------------------------------------------------------------------------------------------------------ clusters


def test_free_clusters_keeps_runs_of_four_at_224() -> None:
    c = np.ones(W, dtype=np.int32)
    c[0:3] = 0  # 3 at the left border: dropped
    c[10:14] = 0  # 4: kept
    c[20:23] = 0  # 3: dropped
    c[100:150] = 0
    c[220:224] = 0  # 4 at the right border: kept
    min_length = SPCConfig().min_length(W)
    assert min_length == 4
    np.testing.assert_array_equal(free_clusters(c, min_length), [[10, 14], [100, 150], [220, 224]])
    np.testing.assert_array_equal(free_clusters(c, 3), [[0, 3], [10, 14], [20, 23], [100, 150], [220, 224]])


def test_free_clusters_edge_cases() -> None:
    np.testing.assert_array_equal(free_clusters(np.zeros(W), 4), [[0, W]])
    assert free_clusters(np.ones(W), 1).shape == (0, 2)
    assert free_clusters(np.zeros(3), 4).shape == (0, 2)
    assert SPCConfig().min_length(2 * W) == 8 and SPCConfig().min_length(16) == 1
    with pytest.raises(VinetrainError, match="min_length 0"):
        free_clusters(np.zeros(W), 0)


def test_column_sums_count_vines() -> None:
    x = np.zeros((3, 5), dtype=bool)
    x[:, 1] = True
    x[0, 4] = True
    np.testing.assert_array_equal(column_sums(x), [0, 3, 0, 0, 1])


def clusters(*pairs: tuple[int, int]) -> np.ndarray:
    return np.array(pairs, dtype=np.int64).reshape(-1, 2)


def test_choose_no_cluster_is_a_fault() -> None:
    assert choose_cluster(clusters(), W, None) is None
    assert choose_cluster(clusters(), W, 100.0) is None


def test_choose_single_cluster_even_on_the_side_or_far_from_the_previous() -> None:
    assert choose_cluster(clusters((0, 10)), W, None) == 0
    assert choose_cluster(clusters((0, 10)), W, 200.0) == 0


def test_choose_first_frame_drops_side_clusters_then_takes_the_largest() -> None:
    cs = clusters((0, 30), (60, 80), (100, 170), (200, 224))
    assert choose_cluster(cs, W, None) == 2  # 70 columns; the sides are 30 and 24
    # The largest is a side cluster: the inner, smaller one wins.
    assert choose_cluster(clusters((0, 100), (120, 140)), W, None) == 1
    # The side limits at w = 224 are columns < 44.8 and > 179.2.
    assert choose_cluster(clusters((45, 60), (150, 180)), W, None) == 1  # 30 columns, last column 179
    assert choose_cluster(clusters((44, 60), (150, 181)), W, None) is None
    assert choose_cluster(clusters((50, 60), (70, 80)), W, None) == 0  # a tie goes to the leftmost


def test_choose_first_frame_all_side_clusters_is_a_fault() -> None:
    assert choose_cluster(clusters((0, 50), (170, 224)), W, None) is None


def test_choose_later_frame_follows_the_previous_abscissa() -> None:
    cs = clusters((10, 40), (100, 130))  # pixel extents [9.5, 39.5] and [99.5, 129.5]
    assert choose_cluster(cs, W, 115.0) == 1
    assert choose_cluster(cs, W, 25.0) == 0
    assert choose_cluster(cs, W, 129.5) == 1
    # 2% of 224 = 4.48 pixels.
    assert choose_cluster(cs, W, 95.1) == 1  # 4.4 from the extent
    assert choose_cluster(cs, W, 95.0) is None  # 4.5
    assert choose_cluster(cs, W, 133.9) == 1
    assert choose_cluster(cs, W, 134.0) is None
    assert choose_cluster(cs, W, 70.0) is None
    near = clusters((10, 40), (46, 60))  # extents end at 39.5 and start at 45.5
    assert choose_cluster(near, W, 42.0) == 0  # 2.5 vs 3.5: the nearest
    assert choose_cluster(near, W, 43.0) == 1


# ---------------------------------------------------------------------------------------------- masks and depth


def test_denoise_rows_zeroes_rows_below_three_percent_of_the_fullest() -> None:
    x = np.zeros((4, 120), dtype=bool)
    x[0, :100] = True  # g = 100, th = 3
    x[1, [5, 50]] = True  # g = 2 < 3: noise
    x[2, [5, 50, 60]] = True  # g = 3: kept
    out = denoise_rows(x)
    np.testing.assert_array_equal(out.sum(axis=1), [100, 0, 3, 0])
    np.testing.assert_array_equal(out[2], x[2])
    assert x[1].sum() == 2  # the input is not modified
    np.testing.assert_array_equal(denoise_rows(np.zeros((3, 4), dtype=bool)), np.zeros((3, 4), dtype=bool))


def test_stray_pixels_in_a_sky_row_do_not_split_the_corridor() -> None:
    mask = corridor_mask((80, 140), height=20)
    mask[:2] = False  # sky
    mask[0, 110] = True  # one false positive in the middle of the corridor
    assert SPCController().step(mask).abscissa == 109.5
    # Without the rule the pixel splits it into [80, 110) and [111, 140); the first frame takes the larger.
    assert SPCController(SPCConfig(noise_factor=0.0)).step(mask).abscissa == 94.5


def test_depth_cut_hand_values_and_no_data() -> None:
    depth = np.array([[1.0, 2.0, 3.0, 4.0], [0.0, 0.0, 1.9, 2.0]])  # max 4, threshold 2
    expected = np.array([[True, False, False, False], [False, False, True, False]])  # zeros are cut (far)
    np.testing.assert_array_equal(depth_cut(depth, 0.5), expected)
    assert depth_cut(np.zeros((2, 3)), 0.5).all()  # no reading at all: no cut
    # NaN and inf are no data as well; the maximum is over the valid readings (4), threshold 2.
    np.testing.assert_array_equal(depth_cut(np.array([[np.nan, 4.0, 1.0, np.inf, -1.0]]), 0.5), [[0, 0, 1, 0, 0]])
    # Raw RealSense millimetres work: the cut is a ratio to the maximum.
    raw = np.array([[1000, 4000, 1999, 2000, 0]], dtype=np.uint16)
    np.testing.assert_array_equal(depth_cut(raw, 0.5), [[1, 0, 1, 0, 0]])
    np.testing.assert_array_equal(depth_cut(np.array([[1.0, 4.0, 3.5]]), 0.9), [[1, 0, 1]])


def test_control_mask_is_and() -> None:
    fused = np.array([[True, True, False, False]])
    kept = np.array([[True, False, True, False]])
    np.testing.assert_array_equal(control_mask(fused, kept), [[True, False, False, False]])
    with pytest.raises(VinetrainError, match="differ in shape"):
        control_mask(fused, kept.T)


def test_far_and_no_data_vines_are_cut_near_ones_stay() -> None:
    mask = np.ones((10, W), dtype=bool)
    depth = np.full((10, W), 1.0)
    depth[:, :100] = 8.0  # far vines on the left (>= 0.5 * 8)
    cmd = SPCController().step(mask, depth)
    assert cmd.abscissa == 49.5 and cmd.w_z_raw > 0
    depth[:, 100:120] = 0.0  # no reading (beyond the range): these vines are cut as well
    cmd = SPCController().step(mask, depth)
    assert cmd.abscissa == 59.5  # free [0, 120)
    assert SPCController().step(mask, np.zeros((10, W))).fault  # no depth data: no cut, no free column


def test_fuse_unions_the_given_masks() -> None:
    a = np.array([[True, False, False]])
    b = np.array([[False, False, True]])
    np.testing.assert_array_equal(fuse([a, b]), [[True, False, True]])
    np.testing.assert_array_equal(fuse(np.stack([a, b])), [[True, False, True]])
    assert not a[0, 2]  # inputs untouched
    with pytest.raises(VinetrainError, match="one shape"):
        fuse([a, a.T])
    with pytest.raises(VinetrainError, match="at least one"):
        fuse([])


def test_fusion_window_of_three_forgets_the_fourth_frame_back() -> None:
    right = np.zeros((8, W), dtype=bool)
    right[:, 150:] = True  # free [0, 150): x_c = 74.5
    left = np.zeros_like(right)
    left[:, :50] = True  # alone: free [50, 224), 174 columns (< 0.8 w = 179.2), x_c = 136.5
    controller = SPCController()
    abscissae = [controller.step(m).abscissa for m in (right, left, left, left, left)]
    # With `right` in the window the union leaves [50, 150) free: x_c = 99.5; three frames later it is gone.
    assert abscissae == [74.5, 99.5, 99.5, 136.5, 136.5]


# -------------------------------------------------------------------------------------------------- blind frames


def test_too_wide_hand_values() -> None:
    # 0.8 x 224 = 179.2: 179 columns are a corridor, 180 are not.
    assert not too_wide((0, 179), W) and too_wide((0, 180), W) and too_wide((44, 224), W)
    assert not too_wide((10, 90), 100) and too_wide((10, 91), 100)  # exactly 80% is kept
    assert not too_wide((0, 112), W, 0.5) and too_wide((0, 113), W, 0.5)
    assert not too_wide((0, W), W, 1.0)


def test_a_frame_without_canopy_is_a_fault_not_a_free_corridor() -> None:
    controller = SPCController()
    assert controller.step(corridor_mask((60, 160))).abscissa == 109.5
    empty = np.zeros((8, W), dtype=bool)
    # The fusion window (S = 3) still holds the corridor for two more frames, then the fused mask is empty too.
    assert [controller.step(empty).abscissa for _ in range(2)] == [109.5, 109.5]
    blind = controller.step(empty)
    assert blind == Command(abscissa=None, v_x_raw=None, w_z_raw=None, v_x=0.0, w_z=0.0, fault=True)
    assert controller.previous_abscissa == 109.5  # kept for the next good frame
    # The row's end: the next row's canopy across the top half at 8 m, the ground below at 1-2 m. The cut at
    # 0.5 x 8 m removes every vine, so nothing is left to steer by.
    vines = np.zeros((8, W), dtype=bool)
    vines[:4] = True
    depth = np.where(vines, 8.0, np.linspace(1.0, 2.0, 8)[:, None])
    assert SPCController().step(vines, depth).fault

A56 = corridor_mask((0, 113))  # free [0, 113): x_c = 56, raw (0.75, 0.25)
A112 = corridor_mask((62, 163))  # free [62, 163): x_c = 112, raw (1, 0)
BLOCKED = np.ones((8, W), dtype=bool)
ONE = SPCConfig(fusion_window=1)  # isolates the EMA from the fusion


def test_ema_recurrence_on_three_frames() -> None:
    controller = SPCController(ONE)
    cmds = [controller.step(m) for m in (A56, A56, A112)]
    assert [c.abscissa for c in cmds] == [56.0, 56.0, 112.0]
    assert (cmds[0].v_x_raw, cmds[0].w_z_raw) == pytest.approx((0.75, 0.25))
    # out_0 = 0; out_t = 0.9 out_{t-1} + 0.1 cmd_t
    assert (cmds[0].v_x, cmds[0].w_z) == pytest.approx((0.075, 0.025))
    assert (cmds[1].v_x, cmds[1].w_z) == pytest.approx((0.1425, 0.0475))
    assert (cmds[2].v_x, cmds[2].w_z) == pytest.approx((0.22825, 0.04275))
    assert controller.ema == pytest.approx((0.22825, 0.04275))


def test_fault_stop_outputs_zero_and_restarts_the_ema() -> None:
    controller = SPCController(ONE, on_fault="stop")
    controller.step(A56)
    controller.step(A56)
    fault = controller.step(BLOCKED)
    assert fault == Command(abscissa=None, v_x_raw=None, w_z_raw=None, v_x=0.0, w_z=0.0, fault=True)
    assert controller.previous_abscissa == 56.0  # kept across the fault
    after = controller.step(A56)
    assert (after.v_x, after.w_z) == pytest.approx((0.075, 0.025))  # from rest again
    assert controller.faults == 1 and controller.frames == 4 and controller.fault_rate == 0.25


def test_fault_hold_repeats_the_last_output() -> None:
    controller = SPCController(ONE, on_fault="hold")
    controller.step(A56)
    controller.step(A56)
    fault = controller.step(BLOCKED)
    assert fault.fault and fault.abscissa is None and fault.v_x_raw is None and fault.w_z_raw is None
    assert (fault.v_x, fault.w_z) == pytest.approx((0.1425, 0.0475))
    after = controller.step(A56)
    assert (after.v_x, after.w_z) == pytest.approx((0.20325, 0.06775))  # the EMA went on from 0.1425


def test_previous_abscissa_survives_a_fault_and_picks_the_corridor() -> None:
    controller = SPCController(ONE)
    controller.step(A56)
    assert controller.step(BLOCKED).fault
    two = np.ones((8, W), dtype=bool)
    two[:, 50:70] = False  # contains 56
    two[:, 100:170] = False  # larger, and what a first frame would take
    assert controller.step(two).abscissa == 59.5
    assert SPCController(ONE).step(two).abscissa == 134.5


def test_reset_forgets_the_state_and_allows_another_size() -> None:
    controller = SPCController(ONE)
    controller.step(A56)
    with pytest.raises(VinetrainError, match=r"\(8, 100\).*\(8, 224\)"):
        controller.step(np.zeros((8, 100), dtype=bool))
    assert controller.frames == 1  # the refused frame changed nothing
    controller.reset()
    assert controller.previous_abscissa is None and controller.ema == (0.0, 0.0) and controller.frames == 0
    narrow = np.zeros((8, 100), dtype=bool)
    narrow[:, :10] = narrow[:, 90:] = True  # free [10, 90): 80 columns, exactly 0.8 w, still a corridor
    assert controller.step(narrow).abscissa == 49.5


def test_input_errors() -> None:
    controller = SPCController()
    with pytest.raises(VinetrainError, match=r"depth shape \(8, 223\) differs from mask shape \(8, 224\)"):
        controller.step(A56, np.ones((8, 223)))
    with pytest.raises(VinetrainError, match="2-D"):
        controller.step(np.zeros(W, dtype=bool))
    with pytest.raises(VinetrainError, match="on_fault 'coast'"):
        SPCController(on_fault="coast")  # type: ignore[arg-type]
    assert controller.frames == 0


# ----------------------------------------------------------------------------------------------------- config


@pytest.mark.parametrize(
    ("field", "value", "allowed"),
    [
        ("fusion_window", 0, "[1, inf)"),
        ("fusion_window", 2.5, "[1, inf)"),
        ("depth_factor", 0.0, "(0, 1]"),
        ("noise_factor", -0.1, "[0, 1]"),
        ("min_cluster_share", 0.0, "(0, 1]"),
        ("side_share", 0.5, "[0, 0.5)"),
        ("neighbourhood_share", 1.5, "[0, 1]"),
        ("max_corridor_share", 0.0, "(0, 1]"),
        ("max_corridor_share", 1.01, "(0, 1]"),
        ("ema_alpha", 1.5, "(0, 1]"),
        ("ema_alpha", float("nan"), "(0, 1]"),
        ("v_max", 0.0, "(0, inf)"),
        ("w_max", -1.0, "(0, inf)"),
    ],
)
def test_config_validation_names_parameter_value_and_range(field: str, value: float, allowed: str) -> None:
    with pytest.raises(VinetrainError) as info:
        SPCConfig(**{field: value})
    message = str(info.value)
    assert message.startswith(f"spc: {field} {value!r}") and allowed in message


def test_config_rejects_non_numbers() -> None:
    with pytest.raises(VinetrainError, match="v_max must be a number"):
        SPCConfig(v_max=True)
    with pytest.raises(VinetrainError, match="ema_alpha must be a number"):
        SPCConfig(ema_alpha="0.1")  # type: ignore[arg-type]
    assert str(_error(ema_alpha=1.5)) == "spc: ema_alpha 1.5 is outside (0, 1]"
    assert "no corridor could be kept" in str(_error(max_corridor_share=0.1, min_cluster_share=0.2))


def _error(**kwargs: float) -> VinetrainError:
    with pytest.raises(VinetrainError) as info:
        SPCConfig(**kwargs)
    return info.value


# ------------------------------------------------------------------------------------------------- properties

shapes = st.one_of(
    st.tuples(st.integers(1, 32), st.integers(1, 48)),
    st.tuples(st.integers(1, 16), st.just(W)),  # the paper's width, with its real min cluster of 4
)


@st.composite
def frames(draw: st.DrawFn) -> tuple[tuple[int, int], list[tuple[np.ndarray, np.ndarray | None]], SPCConfig, str]:
    h, w = draw(shapes)
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    n = draw(st.integers(1, 5))
    seq = []
    for _ in range(n):
        density = draw(st.sampled_from([0.0, 0.02, 0.3, 0.9, 1.0]))
        mask = rng.random((h, w)) < density
        if draw(st.booleans()):  # vine columns, so that corridors of every width and place occur
            mask[:, rng.random(w) < draw(st.floats(0, 1))] = True
        depth = None
        if draw(st.booleans()):
            depth = rng.random((h, w)) * 10
            depth[rng.random((h, w)) < draw(st.sampled_from([0.0, 0.3, 1.0]))] = 0.0
            if draw(st.booleans()):
                depth[rng.random((h, w)) < 0.1] = draw(st.sampled_from([np.nan, np.inf, -1.0]))
        seq.append((mask, depth))
    config = SPCConfig(
        fusion_window=draw(st.integers(1, 4)),
        ema_alpha=draw(st.sampled_from([0.1, 0.5, 1.0])),
        v_max=draw(st.sampled_from([1.0, 0.3])),
        w_max=draw(st.sampled_from([1.0, 2.5])),
    )
    return (h, w), seq, config, draw(st.sampled_from(["stop", "hold"]))


@settings(max_examples=60, deadline=None)
@given(frames())
def test_any_frames_give_a_fault_or_bounded_commands(case) -> None:
    (_, w), seq, config, on_fault = case
    controller = SPCController(config, on_fault=on_fault)
    for mask, depth in seq:
        cmd = controller.step(mask, depth)
        assert 0.0 <= cmd.v_x <= config.v_max and abs(cmd.w_z) <= config.w_max
        if cmd.fault:
            assert cmd.abscissa is None and cmd.v_x_raw is None and cmd.w_z_raw is None
            if on_fault == "stop":
                assert cmd.v_x == 0.0 and cmd.w_z == 0.0
        else:
            assert 0.0 <= cmd.abscissa <= w - 1
            assert 0.0 <= cmd.v_x_raw <= config.v_max and abs(cmd.w_z_raw) <= config.w_max
            assert (cmd.w_z_raw > 0) == (cmd.abscissa < w / 2) or cmd.w_z_raw == 0.0
    assert controller.frames == len(seq)


@settings(max_examples=60, deadline=None)
@given(frames(), st.integers(1, 32), st.integers(1, 300), st.sampled_from(["stop", "hold"]))
def test_an_all_background_mask_is_a_fault_whatever_came_before(case, h, w, on_fault) -> None:
    _, seq, config, _ = case
    controller = SPCController(config, on_fault=on_fault)
    for mask, depth in seq:  # any history, then a fresh size (reset) or the same size
        controller.step(mask, depth)
    if controller.shape != (h, w):
        controller.reset()
    rng = np.random.default_rng(h * w)
    for depth in (None, rng.random((h, w)) * 10, np.zeros((h, w))):
        for _ in range(config.fusion_window):  # flush the window, so the fused mask is empty too
            cmd = controller.step(np.zeros((h, w), dtype=bool), depth)
        assert cmd.fault and cmd.abscissa is None
        if on_fault == "stop":
            assert (cmd.v_x, cmd.w_z) == (0.0, 0.0)


@settings(max_examples=200, deadline=None)
@given(st.integers(8, 400), st.floats(0.3, 1.0), st.data())
def test_a_single_corridor_is_kept_exactly_when_it_is_at_most_the_share(w, share, data) -> None:
    config = SPCConfig(max_corridor_share=share)
    length = data.draw(st.integers(config.min_length(w), w - 1))  # at least one vine column, so not blind
    start = data.draw(st.integers(0, w - length))
    cmd = SPCController(config).step(corridor_mask((start, start + length), width=w))
    assert cmd.fault == (length > share * w)
    if not cmd.fault:
        assert cmd.abscissa == cluster_centre((start, start + length))
