"""Row layouts (vinetrain.world.overhead): the pergola and the orchard close the canopy over the corridor, the vsp
rows stay as they were; geometry, depth against height, curved rows, the field level, SPC against SegMin."""

from __future__ import annotations

import numpy as np
import pytest

from vinetrain.control import SegMinController, SPCController
from vinetrain.core.errors import VinetrainError
from vinetrain.world import Camera, make_world, render
from vinetrain.world.overhead import DEFAULT_ROWS, LAYOUTS, underside

SIZE = (224, 224)
LEVEL = Camera(tilt_deg=0.0)
CLOSED = ("pergola", "orchard")


def upper_band(mask: np.ndarray) -> float:
    """Share of canopy in the top quarter of the frame."""
    return float(mask[: mask.shape[0] // 4].mean())


def test_vsp_is_the_default_and_unchanged() -> None:
    default, vsp = make_world("grugliasco", seed=3), make_world("grugliasco", seed=3, layout="vsp")
    assert default.layout.overhead is None and default.layout.style.name == "vsp"
    pose = default.layout.pose_on_midline(12.0)
    for a, b in zip(render(default, pose, SIZE), render(vsp, pose, SIZE), strict=True):
        assert np.array_equal(a, b)


@pytest.mark.parametrize("layout", CLOSED)
def test_geometry_of_the_layouts(layout: str) -> None:
    for site in ("grugliasco", "baone", "someplace"):
        world = make_world(site, seed=1, layout=layout)
        plants, over = world.layout.plants, world.layout.overhead
        assert world.layout.n_rows == DEFAULT_ROWS[layout]
        # The site keeps its colours and light; the layout brings its rows.
        assert world.appearance.foliage == make_world(site, seed=1).appearance.foliage
        if layout == "pergola":
            assert 2.8 <= world.layout.spacing <= 3.4
            assert 1.7 <= over.low < over.high <= 2.1  # a trellis at about 2 m, leaves hanging under the rows
            assert world.layout.style.pole_height > 1.9  # posts up to the trellis
        else:
            assert 3.5 <= world.layout.spacing <= 5.0
            assert 3.0 <= plants.top.min() and plants.top.max() <= 4.5  # trees 3-4.5 m tall
            assert world.layout.style.pole_height == 0.0
        # Lowest on the row lines, highest over the midlines.
        rows, mids = world.layout.row_offsets, world.layout.corridor_midlines()
        assert underside(world.layout, rows) == pytest.approx(over.low, abs=0.02)
        assert underside(world.layout, mids) == pytest.approx(over.high, abs=0.02)


@pytest.mark.parametrize("layout", CLOSED)
def test_the_canopy_covers_the_upper_band_and_its_depth_is_its_height(layout: str) -> None:
    world = make_world("baone", seed=2, layout=layout, camera=LEVEL)
    _, depth, mask = render(world, world.layout.pose_on_midline(15.0), SIZE)
    assert 0.85 < upper_band(mask) < 1.0  # covered, with a few holes of sky
    # The centre column looks along the midline, parallel to the rows: all its canopy is the overhead, whose
    # underside is at `high` there. A level pinhole camera puts a point at height z on pixel row v where
    # (cam_h - z) / depth = (v + 0.5 - cy) / fy.
    k = LEVEL.intrinsics(*SIZE)
    v = np.arange(SIZE[1])
    column = SIZE[0] // 2
    seen = mask[:, column] & (depth[:, column] > 0)
    assert seen.sum() > 10
    height = LEVEL.height - (v[seen] + 0.5 - k[1, 2]) / k[1, 1] * depth[seen, column]
    assert height == pytest.approx(world.layout.overhead.high, abs=0.03)


def test_the_vsp_corridor_has_sky_and_the_closed_ones_do_not() -> None:
    open_ = make_world("baone", seed=2, camera=LEVEL)
    _, _, mask = render(open_, open_.layout.pose_on_midline(15.0), SIZE)
    assert upper_band(mask) < 0.85
    assert not mask[: SIZE[1] // 4, SIZE[0] // 2].any()  # the sky straight ahead


@pytest.mark.parametrize("layout", CLOSED)
@pytest.mark.parametrize("realism", ["clean", "field"])
def test_curved_rows_and_the_field_level(layout: str, realism: str) -> None:
    world = make_world("grugliasco", seed=0, layout=layout, curve_radius=30.0, realism=realism)
    rgb, depth, mask = render(world, world.layout.pose_on_midline(10.0), SIZE, rng=np.random.default_rng(0))
    assert rgb.shape == (*SIZE[::-1], 3) and depth.shape == mask.shape == SIZE[::-1]
    assert upper_band(mask) > 0.8
    # Depth and mask agree: canopy is seen, so it has a reading where it is in range.
    assert (depth[mask] > 0).mean() > 0.5


@pytest.mark.parametrize("layout", CLOSED)
def test_spc_finds_no_corridor_where_segmin_does(layout: str) -> None:
    world = make_world("baone", seed=0, layout=layout)
    spc, segmin = SPCController(), SegMinController()
    for a in np.arange(10.0, 14.0, 0.5):
        _, depth, mask = render(world, world.layout.pose_on_midline(a), SIZE)
        spc.step(mask, depth)
        command = segmin.step(mask, depth)
        assert not command.fault
        assert abs(command.abscissa - (SIZE[0] - 1) / 2) < 0.15 * SIZE[0]  # near the vanishing point
    assert spc.faults >= spc.frames // 2 if layout == "orchard" else spc.faults == spc.frames


def test_unknown_layout_is_refused() -> None:
    assert LAYOUTS == ("vsp", "pergola", "orchard")
    with pytest.raises(VinetrainError, match="layout"):
        make_world("grugliasco", layout="espalier")
