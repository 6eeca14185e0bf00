"""The `photo` realism level (vinetrain.world.photo) and the wide-angle lens (vinetrain.world.lens): the lens model
against hand-worked values and the ground plane, the carrier's shadow, and frames whose canopy sits where real
rows' canopy does."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from vinetrain.world import Camera, lens, lighting, make_world, photo, render
from vinetrain.world.camera import Pose

SIZE = (160, 120)


def test_the_pinhole_render_covers_the_corner_rays_of_the_lens():
    camera = Camera(hfov_deg=90.0, vfov_deg=math.degrees(2 * math.atan(0.75)), distortion=0.2)
    # tan 45 = 1 and tan = 0.75; the corner's r^2 = 1 + 0.5625 stretches both by 1 + 0.2 * 1.5625 = 1.3125.
    assert lens.pinhole_extent(camera) == pytest.approx((1.3125, 0.984375))
    k_out = camera.intrinsics(*SIZE)
    k_cast, cast_w, cast_h = lens.pinhole_render(camera, *SIZE)
    map_x, map_y = lens.lens_maps(camera, k_out, k_cast, *SIZE)
    # The corner pixel's ray, worked by hand from its normalised coordinates, lands where the map says.
    x, y = (0.5 - 80) / k_out[0, 0], (0.5 - 60) / k_out[1, 1]
    stretch = 1 + 0.2 * (x * x + y * y)
    assert map_x[0, 0] == pytest.approx(x * stretch * k_cast[0, 0] + k_cast[0, 2] - 0.5, abs=1e-3)
    assert map_y[0, 0] == pytest.approx(y * stretch * k_cast[1, 1] + k_cast[1, 2] - 0.5, abs=1e-3)
    assert -0.5 <= map_x.min() and map_x.max() <= cast_w - 0.5 and -0.5 <= map_y.min() and map_y.max() <= cast_h - 0.5
    # Near the centre the lens is a pinhole: one output pixel steps one pixel's angle.
    centre_step = (map_x[60, 81] - map_x[60, 80]) / k_cast[0, 0]
    assert centre_step == pytest.approx(1 / k_out[0, 0], rel=1e-3)


def test_through_the_lens_the_ground_keeps_its_exact_depth():
    """A level camera at height h sees flat ground at z-depth h / y_pinhole; through the lens the pixel at image
    height y_image looks along y_pinhole = y_image * (1 + k r^2)."""
    camera = Camera(hfov_deg=100.0, vfov_deg=80.0, height=1.0, tilt_deg=0.0, distortion=0.3)
    world = make_world("grugliasco", seed=3, camera=camera)
    pose = world.layout.pose_on_midline(30.0)
    _, depth, mask = render(world, pose, SIZE)
    k = camera.intrinsics(*SIZE)
    v, u = np.arange(100, 120), 80
    x, y = (u + 0.5 - k[0, 2]) / k[0, 0], (v + 0.5 - k[1, 2]) / k[1, 1]
    expected = camera.height / (y * (1 + 0.3 * (x * x + y * y)))
    assert not mask[100:, u].any()
    np.testing.assert_allclose(depth[100:, u], expected, rtol=0.02)  # nearest-pixel remap: within a pixel's ray


def test_vignetting_darkens_the_corners_by_its_share():
    out = lens.vignette(np.ones((101, 201, 3), np.float32), 0.4)
    assert out[50, 100] == pytest.approx(1.0, abs=1e-3)
    assert out[0, 0, 0] == pytest.approx(0.6, abs=0.02) and out[100, 200, 1] == pytest.approx(0.6, abs=0.02)


def test_the_carrier_shadow_darkens_ground_only_where_the_body_is():
    scene = photo.PhotoScene(shadow_strength=0.5, shadow_centre=0.0, shadow_width=0.1, shadow_reach=0.3)
    rgb = np.ones((120, 160, 3), np.float32)
    mask = np.zeros((120, 160), bool)
    mask[110:, 75:85] = True  # canopy in the shadow's way stays lit
    out = photo.carrier_shadow(rgb, mask, scene, Pose(0.0, 0.0, 0.0))
    assert out[118, 70, 0] == pytest.approx(0.5, abs=0.05)  # the body, beside the canopy patch
    assert np.all(out[mask] == 1.0) and np.all(out[:40] == 1.0)  # above the reach, and the canopy: untouched
    assert np.all(out[:, :40] == 1.0)
    none = photo.PhotoScene(0.0, 0.0, 0.1, 0.3)
    assert photo.carrier_shadow(rgb, mask, none, Pose(0.0, 0.0, 0.0)) is rgb


def test_photo_sites_draw_camera_and_plants_from_the_ranges_of_real_rows():
    for index in range(6):
        world = make_world(f"photo-{index}", seed=1, realism="photo")
        camera, look = world.camera, world.appearance
        assert world.realism == "photo" and world.field is not None
        assert photo.HFOV_DEG[0] <= camera.hfov_deg <= photo.HFOV_DEG[1]
        assert photo.HEIGHT_M[0] <= camera.height <= photo.HEIGHT_M[1]
        assert photo.DISTORTION[0] <= camera.distortion <= photo.DISTORTION[1]
        assert photo.CORDON_M[0] <= look.canopy_bottom[0] <= photo.CORDON_M[1]
        assert look.canopy_top[0] - look.canopy_bottom[0] <= photo.CANOPY_HEIGHT_M[1] * 1.15 + 1e-9
    # The same site and seed, the same world; a field world is not touched by the photo level's draws.
    assert make_world("photo-1", seed=1, realism="photo").camera == make_world("photo-1", seed=1,
                                                                                 realism="photo").camera
    assert make_world("photo-1", seed=1, realism="field").camera == Camera()


def test_photo_frames_put_less_canopy_higher_in_the_frame_than_field_frames():
    """What the level is for: the field world's canopy fills the top half like an alley of trees; in real rows'
    footage it is a band from the cordon up, a tenth to a quarter of the frame (../shared/real-frames: 9-22%)."""
    shares, middles = {}, {}
    for realism in ("field", "photo"):
        masks = []
        for index in range(8):
            world = make_world(f"band-{index}", seed=2, realism=realism, length=60.0)
            masks.append(render(world, world.layout.pose_on_midline(20.0), SIZE)[2])
        shares[realism] = np.mean([m.mean() for m in masks])
        middles[realism] = np.mean([np.median(np.nonzero(m)[0]) / SIZE[1] for m in masks if m.any()])
    assert shares["photo"] < 0.75 * shares["field"] and 0.05 < shares["photo"] < 0.3
    assert middles["photo"] > middles["field"]  # nearer the horizon: the band, not the top of the frame


def test_synth_and_simulate_take_the_photo_level(tmp_path):
    from typer.testing import CliRunner

    from vinetrain.cli import app
    from vinetrain.core.io import read_depth, read_json, read_mask

    runner = CliRunner()
    done = runner.invoke(app, ["synth", str(tmp_path / "s"), "--sites", "p1", "--frames", "1", "--size", "64x48",
                               "--realism", "photo"])
    assert done.exit_code == 0, done.output
    assert read_json(tmp_path / "s" / "synth.json")["realism"] == "photo"
    mask = read_mask(tmp_path / "s" / "p1" / "masks" / "p1_centre_0000.png")
    depth = read_depth(tmp_path / "s" / "p1" / "depth" / "p1_centre_0000.png")
    assert mask.shape == depth.shape == (48, 64) and 0 < mask.mean() < 1 and (depth > 0).mean() > 0.3
    done = runner.invoke(app, ["simulate", "--oracle", "--realism", "photo", "--trials", "1", "--row-length", "1",
                               "--image-size", "64", "--json", str(tmp_path / "sim.json")])
    assert done.exit_code == 0, done.output
    assert read_json(tmp_path / "sim.json")["settings"]["realism"] == "photo"



def test_leaf_light_scales_the_light_of_the_leaves_and_nothing_else():
    """A leaf's colour is (its light x the gain + glint) through the haze, affine in the gain: the step from gain 1
    to 2 equals the step from 2 to 3 on leaves and shoots, and wood, wire and weeds do not move."""
    base = make_world("leaf-light", seed=4, realism="photo", length=60.0)
    n = 40
    a = np.linspace(10.0, 30.0, n)
    row, plant = np.full(n, 2), np.arange(n) % len(base.layout.plants.a)
    z = np.float32(base.appearance.canopy_bottom[0]) + np.linspace(0.05, 0.3, n, dtype=np.float32)
    kind = np.arange(n) % 5  # 0, 1: leaf; 2: shoot; 3: weed; 4: wire (wood where neither)
    is_shoot, is_weed, is_wire = kind == 2, kind == 3, kind == 4
    is_canopy = kind <= 2
    colours = []
    for gain in (1.0, 2.0, 3.0):
        world = dataclasses.replace(base, photo=dataclasses.replace(base.photo, leaf_light=gain))
        colours.append(lighting.shade_plants(world, base.layout.pose_on_midline(5.0), a, row, plant, z,
                                             np.full(n, 4.0), is_canopy, is_shoot, is_weed, is_wire, np.full(n, 0.01)))
    one, two, three = colours
    np.testing.assert_allclose(three - two, two - one, atol=1e-5)
    assert np.all(two[is_canopy] > one[is_canopy])  # and leaves do get brighter
    assert np.array_equal(one[~is_canopy], two[~is_canopy])


def test_photo_sites_draw_their_leaf_light_across_the_range():
    gains = [make_world(f"photo-{index}", seed=1, realism="photo").photo.leaf_light for index in range(12)]
    assert all(photo.LEAF_LIGHT[0] <= gain <= photo.LEAF_LIGHT[1] for gain in gains)
    assert max(gains) - min(gains) > 0.5 * (photo.LEAF_LIGHT[1] - photo.LEAF_LIGHT[0])


def _canopy_mask(world) -> np.ndarray:
    return render(world, world.layout.pose_on_midline(20.0), SIZE)[2]


def test_leaf_gaps_speckle_the_canopy_and_keep_most_of_its_share():
    """A heavy weight cuts leaf-sized holes (and fills some clump-sized ones), so canopy and background alternate
    far more often along the image rows than with the clumps' holes alone, and the canopy keeps most of its share."""
    base = make_world("leaf-gaps", seed=2, realism="photo", length=60.0)

    def with_gaps(weight: float) -> np.ndarray:
        return _canopy_mask(dataclasses.replace(base, photo=dataclasses.replace(base.photo, leaf_gaps=weight)))

    clumps, speckled = with_gaps(0.0), with_gaps(2.0)

    def transitions(mask: np.ndarray) -> int:
        return int((mask[:, 1:] != mask[:, :-1]).sum())

    assert clumps.any() and transitions(speckled) > 1.5 * transitions(clumps)
    assert 0.5 * clumps.mean() < speckled.mean() < 1.5 * clumps.mean()


def test_photo_sites_draw_their_leaf_gaps_across_the_range():
    weights = [make_world(f"photo-{index}", seed=1, realism="photo").photo.leaf_gaps for index in range(12)]
    assert all(photo.LEAF_GAPS[0] <= weight <= photo.LEAF_GAPS[1] for weight in weights)
    assert max(weights) - min(weights) > 0.5 * (photo.LEAF_GAPS[1] - photo.LEAF_GAPS[0])
