"""The `field` realism level: validation, masks that stay the geometry's canopy, RealSense-like depth, determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vinetrain.core.errors import VinetrainError
from vinetrain.synth import SynthConfig, synth
from vinetrain.world import Camera, Motion, Pose, make_world, render
from vinetrain.world import field as fld

SIZE = (224, 224)


@pytest.fixture(scope="module")
def worlds():
    # A level camera: no homography, so every pixel's depth back-projects exactly.
    level = Camera(tilt_deg=0.0)
    return make_world("grugliasco", seed=3, camera=level), make_world("grugliasco", seed=3, camera=level,
                                                                       realism="field")


def pose_of(world, yaw_deg: float = 0.0, a: float = 30.0) -> Pose:
    return world.layout.pose_on_midline(a, yaw_offset=math.radians(yaw_deg))


def heights(world, pose: Pose, depth: np.ndarray, v: np.ndarray) -> np.ndarray:
    k = world.camera.intrinsics(*SIZE)
    return world.camera.height - (v + 0.5 - k[1, 2]) / k[1, 1] * depth


def test_unknown_realism_is_refused():
    with pytest.raises(VinetrainError, match="realism = 'foggy' is not one of clean, field"):
        make_world("grugliasco", realism="foggy")
    with pytest.raises(VinetrainError, match="synth settings: realism"):
        SynthConfig(realism="Field")


def test_field_keeps_the_rows_and_changes_the_look(worlds):
    clean, field = worlds
    assert clean.realism == "clean" and field.realism == "field"
    np.testing.assert_array_equal(clean.layout.plants.key, field.layout.plants.key)
    pose = pose_of(clean, yaw_deg=20.0)
    rgb_clean, _, mask_clean = render(clean, pose, SIZE)
    rgb_field, _, mask_field = render(field, pose, SIZE)
    assert np.mean(np.abs(rgb_clean.astype(int) - rgb_field.astype(int))) > 5
    # Same plants, so the canopy covers about the same share of the frame.
    assert abs(mask_field.mean() - mask_clean.mean()) < 0.05


def test_field_canopy_is_the_geometry(worlds):
    """Masks differ from the clean ones only where the field level changes the plants' outline: near the canopy's
    top (lobes, shoots) and bottom (hanging leaves), and at the foot (weeds); every canopy pixel is on a row."""
    clean, field = worlds
    look, scene = field.appearance, field.field
    top_band = (look.canopy_top[0] - fld.OUTLINE_AMPLITUDE_M, look.canopy_top[1] + fld.SHOOT_MAX_M + 0.06)
    bottom_band = (look.canopy_bottom[0] - fld.HANGING_M, look.canopy_bottom[1] + 0.01)
    weed_top = fld.WEED_REACH * scene.weed_height
    in_bands, total = 0, 0
    for yaw in (0.0, 23.5, -23.5):
        pose = pose_of(clean, yaw)
        _, depth_clean, mask_clean = render(clean, pose, SIZE)
        _, depth_field, mask_field = render(field, pose, SIZE)  # no rng: depth exact except its holes
        v, u = np.nonzero(mask_field != mask_clean)
        depth = np.where(mask_field, depth_field, depth_clean)[v, u]
        known = depth > 0
        z = heights(field, pose, depth[known], v[known])
        in_bands += np.sum(((z > top_band[0]) & (z < top_band[1])) | ((z > bottom_band[0]) & (z < bottom_band[1]))
                           | (z < weed_top))
        total += len(z)
        # Every canopy pixel of the field frame back-projects into a canopy's thickness of a row.
        v, u = np.nonzero(mask_field & (depth_field > 0))
        k = field.camera.intrinsics(*SIZE)
        xc = (u + 0.5 - k[0, 2]) / k[0, 0]
        cos, sin = math.cos(pose.yaw), math.sin(pose.yaw)
        lateral = pose.y + depth_field[v, u] * (sin - xc * cos)
        gap = np.abs(lateral[:, None] - field.layout.row_offsets[None, :]).min(axis=1)
        assert np.quantile(gap, 0.99) <= look.canopy_thickness[1] / 2 + 0.05
    assert total > 200
    assert in_bands / total > 0.9


def test_depth_has_holes_at_edges_and_thin_things(worlds):
    clean, field = worlds
    pose = pose_of(clean, 20.0)
    _, exact, _ = render(clean, pose, SIZE)
    _, depth, _ = render(field, pose, SIZE, rng=np.random.default_rng(0))
    seen = exact > 0
    lost = seen & (depth == 0)
    assert 0.01 < lost.sum() / seen.sum() < 0.3
    # Holes sit next to depth steps (stereo shadow, edges) or on wires and shoots, not in the open.
    step = np.zeros_like(seen)
    jump = np.abs(np.diff(exact, axis=1)) > 0.05 * np.maximum(exact[:, 1:], exact[:, :-1])
    step[:, 1:] |= jump
    step[:, :-1] |= jump
    near_step = np.zeros_like(step)
    for s in range(-12, 13):
        near_step |= np.roll(step, s, axis=1)
    assert (lost & near_step).sum() / lost.sum() > 0.7


def test_depth_noise_grows_with_distance_squared(worlds):
    """On the flat ground the noisy depth minus the exact one has a std of c * z^2."""
    _, field = worlds
    pose = pose_of(field)
    _, exact, _ = render(field, pose, SIZE)
    noisy = np.concatenate([render(field, pose, SIZE, rng=np.random.default_rng(i))[1][None] for i in range(4)])
    both = (noisy > 0) & (exact > 0)[None]
    error = (noisy - exact[None])[both]
    z = np.broadcast_to(exact, noisy.shape)[both]
    c = field.field.depth_noise
    stds = []
    for low, high in ((0.8, 1.5), (2.0, 3.0), (4.0, 6.0)):
        chosen = (z > low) & (z < high)
        assert chosen.sum() > 300
        stds.append(np.std(error[chosen]))
        assert stds[-1] == pytest.approx(c * np.mean(z[chosen] ** 2), rel=0.2)
    assert stds[0] < stds[1] < stds[2]


def test_field_is_deterministic_and_motion_matters(worlds):
    _, field = worlds
    base = pose_of(field, 10.0)
    pose = Pose(base.x, base.y, base.yaw, pitch=0.01, roll=-0.01)
    motion = Motion(speed=1.1, yaw_rate=0.6, pitch_rate=0.1)
    first = render(field, pose, SIZE, rng=np.random.default_rng(7), motion=motion)
    again = render(make_world("grugliasco", seed=3, camera=field.camera, realism="field"), pose, SIZE,
                   rng=np.random.default_rng(7), motion=motion)
    for a, b in zip(first, again, strict=True):
        assert a.tobytes() == b.tobytes()
    still = render(field, pose, SIZE, rng=np.random.default_rng(7))
    assert not np.array_equal(first[0], still[0])
    np.testing.assert_array_equal(first[2], still[2])  # motion blurs the image, never the truth


def test_overcast_sites_exist_and_presets_keep_their_sun():
    overcast = [make_world(f"site{i}", seed=0, realism="field").field.overcast for i in range(16)]
    assert 0 < sum(overcast) < 16
    assert not make_world("baone", realism="field").field.overcast


def test_synth_field_same_seed_same_bytes(tmp_path):
    config = SynthConfig(sites=["vigna"], frames=1, width=96, height=72, realism="field")
    first, second = synth(tmp_path / "one", config), synth(tmp_path / "two", config)
    files = sorted(p.relative_to(first) for p in first.rglob("*") if p.is_file())
    assert files and all((first / f).read_bytes() == (second / f).read_bytes() for f in files)
    clean = synth(tmp_path / "clean", SynthConfig(sites=["vigna"], frames=1, width=96, height=72))
    image = "vigna/images/vigna_centre_0000.jpg"
    assert (clean / image).read_bytes() != (first / image).read_bytes()
