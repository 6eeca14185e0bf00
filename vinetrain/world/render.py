"""Render RGB, depth and the true canopy mask of a World from a robot pose.

The scene is rendered for a level camera by casting one horizontal ray per image column against the row centre
lines. The rows are vertical walls, so every hit is a vertical line in the world and each pixel of the column
maps linearly to a height on it: a pixel is canopy when its height falls inside that plant's canopy envelope and
not in a hole. The camera's tilt and the bumps' pitch and roll are a pure rotation about the optical centre, an
exact homography of the level image, applied at the end with OpenCV.

At the `field` realism level (world.field set) the same casting sees extra geometry (ragged outline, shoots,
weeds) from `field`, is shaded by `lighting` and goes through the faults of a real camera in `sensor`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import cv2
import numpy as np

from vinetrain.core.errors import VinetrainError
from vinetrain.world import field as fld
from vinetrain.world import geometry as geo
from vinetrain.world import lens, lighting, overhead, photo, sensor
from vinetrain.world.camera import Motion, Pose, rotation_to_level
from vinetrain.world.noise import sample
from vinetrain.world.world import World

CANOPY, WOOD, WIRE, WEED, SHOOT = 1, 2, 3, 4, 5  # WEED and SHOOT only at the field level
FAR_DISTANCE = 80.0  # beyond this rows are below a pixel at any size we render; the ground and haze take over
TEXEL_M = 0.025  # texture resolution on the canopy
GROUND_TEXEL_M = 0.03
MAX_FACE_OFFSET_M = 1.0  # caps the canopy-thickness correction for rays grazing a row
RECESS = 0.6  # field level: share of the canopy's thickness by which hole rims lie behind its face
WIRE_GREY = (0.5, 0.5, 0.52)


@dataclass(frozen=True)
class Frame:
    rgb: np.ndarray  # float32 HxWx3 linear RGB
    z_depth: np.ndarray  # float32 HxW, metres along the optical axis, 0 for sky
    mask: np.ndarray  # bool HxW, true canopy
    fragile: np.ndarray | None = None  # bool HxW, field level: where stereo depth fails (thin or mirror-like)


def render(
    world: World,
    pose: Pose,
    size: tuple[int, int] = (224, 224),
    rng: np.random.Generator | None = None,
    motion: Motion | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Render `world` from `pose` at `size` = (width, height).

    Returns rgb uint8 HxWx3, depth float32 HxW in metres (z-depth; 0 = no data: sky, or beyond the camera's
    range) and the true canopy mask, bool HxW. Sensor effects (noise, motion blur) need `rng`; without it
    the image is noise-free. At the field level `motion` adds rolling shutter and motion blur. The result is a
    pure function of the arguments.
    """
    width, height = size
    camera = world.camera
    k_out = camera.intrinsics(width, height)
    k_cast, cast_w, cast_h = lens.pinhole_render(camera, width, height) if camera.distortion else (k_out, width,
                                                                                                   height)
    pitch = math.radians(camera.tilt_deg) + pose.pitch
    if abs(pitch) < 1e-9 and abs(pose.roll) < 1e-9:
        frame = _render_level(world, pose, k_cast, cast_w, cast_h)
    else:
        frame = _render_rotated(world, pose, k_cast, cast_w, cast_h, pitch, pose.roll)
    frame = _through_lens(world, pose, frame, k_out, k_cast, width, height)
    depth = np.where(frame.z_depth <= camera.max_range, frame.z_depth, 0.0).astype(np.float32)
    if world.field is None:
        return sensor.clean_image(frame.rgb, world, rng), depth, frame.mask
    rgb = sensor.field_image(frame.rgb, world, pose, k_out, motion, rng)
    assert frame.fragile is not None  # a field world's frames mark where stereo fails
    return rgb, sensor.field_depth(depth, frame.fragile, world, k_out, rng), frame.mask


def _through_lens(world: World, pose: Pose, frame: Frame, k_out: np.ndarray, k_cast: np.ndarray, width: int,
                  height: int) -> Frame:
    """The pinhole render through the camera's lens (distortion, then vignetting), with the photo level's carrier
    shadow on the ground; a plain pinhole frame as it is."""
    camera = world.camera
    if camera.distortion:
        maps = lens.lens_maps(camera, k_out, k_cast, width, height)
        frame = Frame(rgb=lens.through_lens(frame.rgb, maps, nearest=False),
                      z_depth=lens.through_lens(frame.z_depth, maps, nearest=True),
                      mask=lens.through_lens(frame.mask, maps, nearest=True),
                      fragile=None if frame.fragile is None else lens.through_lens(frame.fragile, maps, nearest=True))
    rgb = frame.rgb
    if world.photo is not None:
        rgb = photo.carrier_shadow(rgb, frame.mask, world.photo, pose)
    if camera.vignetting:
        rgb = lens.vignette(rgb, camera.vignetting)
    return dataclasses.replace(frame, rgb=rgb)


def _render_rotated(
    world: World, pose: Pose, k_out: np.ndarray, width: int, height: int, pitch: float, roll: float
) -> Frame:
    rotation = rotation_to_level(pitch, roll)
    # Output pixels along the border, seen from the level camera, bound the level image that must be rendered.
    edge = np.linspace(0.0, 1.0, 33)
    border = np.concatenate(
        [
            np.stack([edge * width, np.zeros_like(edge)], 1),
            np.stack([edge * width, np.full_like(edge, height)], 1),
            np.stack([np.zeros_like(edge), edge * height], 1),
            np.stack([np.full_like(edge, width), edge * height], 1),
        ]
    )
    rays = rotation @ np.linalg.inv(k_out) @ np.vstack([border.T, np.ones(len(border))])
    if np.any(rays[2] <= 0.05):
        raise VinetrainError("camera tilt plus terrain pitch is too steep for this field of view")
    projected = (k_out @ (rays / rays[2]))[:2]
    low = np.floor(projected.min(axis=1)) - 2
    high = np.ceil(projected.max(axis=1)) + 2
    k_level = k_out.copy()
    k_level[0, 2] -= low[0]
    k_level[1, 2] -= low[1]
    level_w, level_h = (int(v) for v in high - low)
    level = _render_level(world, pose, k_level, level_w, level_h)

    to_level = k_level @ rotation @ np.linalg.inv(k_out)
    level_norm = _ray_norms(k_level, level_w, level_h)
    out_norm = _ray_norms(k_out, width, height)
    warp = lambda image, interp: cv2.warpPerspective(  # noqa: E731
        image, to_level, (width, height), flags=interp | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_REPLICATE
    )
    rgb = warp(level.rgb, cv2.INTER_LINEAR)
    # Range, unlike z-depth, does not change under a rotation about the optical centre: warp it, then re-project.
    distance = warp((level.z_depth * level_norm).astype(np.float32), cv2.INTER_NEAREST)
    mask = warp(level.mask.astype(np.uint8), cv2.INTER_NEAREST).astype(bool)
    fragile = None if level.fragile is None else warp(level.fragile.astype(np.uint8), cv2.INTER_NEAREST) > 0
    return Frame(rgb=rgb, z_depth=distance / out_norm, mask=mask, fragile=fragile)


def _ray_norms(k: np.ndarray, width: int, height: int) -> np.ndarray:
    xc = (np.arange(width) + 0.5 - k[0, 2]) / k[0, 0]
    yc = (np.arange(height) + 0.5 - k[1, 2]) / k[1, 1]
    return np.sqrt(1.0 + xc[None, :] ** 2 + yc[:, None] ** 2).astype(np.float32)


@dataclass(frozen=True)
class _Rays:
    """One horizontal ray per image column of a level camera."""

    xc: np.ndarray  # normalised image x of each column
    yc: np.ndarray  # normalised image y of each pixel row
    n_u: np.ndarray  # horizontal length of each column's camera ray (z = 1)
    directions: np.ndarray  # (width, 2) unit ray directions on the ground plane


def _render_level(world: World, pose: Pose, k: np.ndarray, width: int, height: int) -> Frame:
    rays = _column_rays(pose, k, width, height)
    layers = _row_layers(world, pose, rays)
    layer, v, z = _candidates(world, layers, rays, k, height)
    pixel, winner_layer, kind = _nearest_hits(world, layers, layer, v, z, width, height)
    rgb = np.empty((height * width, 3), np.float32)
    z_depth = np.zeros(height * width, np.float32)
    mask = np.zeros(height * width, bool)
    winner_z = z[winner_layer[1]]
    z_depth[pixel] = layers.t[winner_layer[0]] * layers.inv_norm[winner_layer[0]]
    fragile = None
    if world.field is None:
        rgb[pixel] = _shade_plants(world, layers, winner_layer[0], kind, winner_z, pose)
        mask[pixel] = kind == CANOPY
    else:
        hit = winner_layer[0]
        is_canopy = (kind == CANOPY) | (kind == SHOOT)
        rgb[pixel] = lighting.shade_plants(
            world, pose, layers.a[hit], layers.row[hit], layers.plant[hit], winner_z, layers.t[hit], is_canopy,
            kind == SHOOT, kind == WEED, kind == WIRE, layers.t[hit] / k[0, 0] / layers.sin_incidence[hit],
        )
        mask[pixel] = is_canopy
        # The canopy is a volume: leaves at a hole's rim are seen deeper in it than the clumps' outer face.
        leafy = kind == CANOPY
        leaf, plant = hit[leafy], layers.plant[hit[leafy]]
        share = lighting.clump_share(world, layers.a[leaf], winner_z[leafy], layers.row[leaf], plant)
        into = RECESS * world.layout.plants.thickness[plant] * (1.0 - share)
        along_ray = np.minimum(into / layers.sin_incidence[leaf], MAX_FACE_OFFSET_M)
        z_depth[pixel[leafy]] += (along_ray * layers.inv_norm[leaf]).astype(np.float32)
        fragile = np.zeros(height * width, bool)
        fragile[pixel] = (kind == WIRE) | (kind == SHOOT)
    if world.layout.overhead is not None:
        # Before the sky, so that the sky is not shaded where the canopy overhead hides it.
        painted = overhead.paint(world, pose, rays.directions, rays.n_u, rays.yc, rgb, z_depth, mask, fragile)
        pixel = np.concatenate([pixel, painted])
    _fill_ground_and_sky(world, pose, rays, pixel, rgb, z_depth, width, height, fragile)
    return Frame(
        rgb=rgb.reshape(height, width, 3), z_depth=z_depth.reshape(height, width), mask=mask.reshape(height, width),
        fragile=None if fragile is None else fragile.reshape(height, width),
    )


def _column_rays(pose: Pose, k: np.ndarray, width: int, height: int) -> _Rays:
    fx, fy, cx, cy = k[0, 0], k[1, 1], k[0, 2], k[1, 2]
    xc = (np.arange(width) + 0.5 - cx) / fx
    yc = ((np.arange(height) + 0.5 - cy) / fy).astype(np.float32)
    n_u = np.sqrt(1.0 + xc * xc)
    forward = np.array([math.cos(pose.yaw), math.sin(pose.yaw)])
    right = np.array([math.sin(pose.yaw), -math.cos(pose.yaw)])
    directions = (forward[None, :] + xc[:, None] * right[None, :]) / n_u[:, None]
    return _Rays(xc=xc, yc=yc, n_u=n_u, directions=directions)


def _row_layers(world: World, pose: Pose, rays: _Rays) -> _Layers:
    """Where each column's ray meets each row's canopy face, nearest first."""
    layout = world.layout
    hits = layout.intersect((pose.x, pose.y), rays.directions, FAR_DISTANCE)
    plants = layout.plants
    key = hits.row * geo.ROW_KEY_STRIDE + hits.a
    plant = _nearest(plants.key, key)
    # The rays meet the near face of the canopy, half its thickness before the centre line.
    distance = hits.distance - np.minimum(plants.thickness[plant] / 2 / hits.sin_incidence, MAX_FACE_OFFSET_M)
    distance = np.where(np.isfinite(hits.distance), np.maximum(distance, 0.05), np.inf)
    return _Layers(
        t=distance.ravel().astype(np.float32),
        a=hits.a.ravel().astype(np.float32),
        row=hits.row.ravel(),
        plant=plant.ravel(),
        pole_gap=np.abs(key - plants.pole_key[_nearest(plants.pole_key, key)]).ravel().astype(np.float32),
        inv_norm=np.repeat(1.0 / rays.n_u, distance.shape[1]).astype(np.float32),
        sin_incidence=hits.sin_incidence.ravel().astype(np.float32),
        per_column=distance.shape[1],
    )


def _candidates(world: World, layers: _Layers, rays: _Rays, k: np.ndarray,
                height: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Candidate (layer, pixel row) pairs and the world height z each pixel's ray has at that layer.

    The pixels of each column whose ray is between the ground and the top of the plants where it meets that
    layer. Far layers span few pixels, so this stays a few times H x W.
    """
    cam_h = world.camera.height
    top = (geo.MAX_PLANT_HEIGHT if world.field is None else fld.MAX_HEIGHT_M) + world.layout.style.height_gain
    fy, cy = k[1, 1], k[1, 2]
    width, n_layers = len(rays.n_u), layers.per_column
    distance = layers.t.reshape(width, n_layers)
    finite = np.isfinite(distance)
    safe = np.where(finite, distance, 1.0)
    v_top = np.ceil(cy + fy * (cam_h - top) * rays.n_u[:, None] / safe - 0.5)
    v_bottom = np.floor(cy + fy * cam_h * rays.n_u[:, None] / safe - 0.5)
    v0 = np.clip(v_top, 0, height).astype(np.int32)
    v1 = np.clip(v_bottom, -1, height - 1).astype(np.int32)
    counts = np.where(finite, np.maximum(v1 - v0 + 1, 0), 0).ravel()
    layer = np.repeat(np.arange(width * n_layers, dtype=np.int32), counts)
    starts = np.repeat((np.cumsum(counts) - counts).astype(np.int32), counts)
    v = v0.ravel()[layer] + (np.arange(len(layer), dtype=np.int32) - starts)
    z = cam_h - rays.yc[v] * layers.t[layer] * layers.inv_norm[layer]
    return layer, v, z


def _nearest_hits(world: World, layers: _Layers, layer: np.ndarray, v: np.ndarray, z: np.ndarray, width: int,
                  height: int) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray], np.ndarray]:
    """The depth test: per pixel, the nearest candidate that hits a plant, wire or pole.

    Returns the flat pixel indices, (their layer, their candidate index) and what they hit.
    """
    n_layers = layers.per_column
    kind = _classify(world, layers, layer, z)
    hit = np.flatnonzero(kind)
    column, depth_rank = np.divmod(layer[hit], n_layers)
    pixel = v[hit] * width + column
    nearest_rank = np.full(width * height, n_layers, np.int32)
    np.minimum.at(nearest_rank, pixel, depth_rank)
    first = depth_rank == nearest_rank[pixel]
    winner, pixel = hit[first], pixel[first]
    return pixel, (layer[winner], winner), kind[winner]


def _fill_ground_and_sky(world: World, pose: Pose, rays: _Rays, covered: np.ndarray, rgb: np.ndarray,
                         z_depth: np.ndarray, width: int, height: int, fragile: np.ndarray | None) -> None:
    """Every pixel no plant covers is ground (rays going down) or sky; field puddles are marked `fragile`."""
    layout, look, tex, cam_h = world.layout, world.appearance, world.textures, world.camera.height
    open_sky = np.ones((height, width), bool)
    open_sky.ravel()[covered] = False
    below_horizon = (rays.yc > 1e-6)[:, None]
    gv, gu = np.nonzero(open_sky & below_horizon)
    ground_t = cam_h * rays.n_u[gu] / rays.yc[gv]
    directions = rays.directions
    ga, gl = layout.to_rows(pose.x + ground_t * directions[gu, 0], pose.y + ground_t * directions[gu, 1])
    ground_pixel = gv * width + gu
    if world.field is None:
        rgb[ground_pixel] = _shade_ground(world, ga, gl, ground_t)
    else:
        assert fragile is not None  # kept for a field world
        rgb[ground_pixel], fragile[ground_pixel] = lighting.shade_ground(world, ga, gl, ground_t)
    z_depth[ground_pixel] = ground_t / rays.n_u[gu]
    sv, su = np.nonzero(open_sky & ~below_horizon)
    elevation_tan = -rays.yc[sv] / rays.n_u[su]
    sky = _shade_sky(look, tex, directions[su], elevation_tan)
    if world.field is not None:
        sky = lighting.shade_sky(world, sky, directions[su], elevation_tan)
    rgb[sv * width + su] = sky


@dataclass(frozen=True)
class _Layers:
    """Where each column's ray meets each row, flattened (column-major over the depth-ordered hits)."""

    t: np.ndarray  # horizontal distance to the canopy face
    a: np.ndarray  # along-row coordinate
    row: np.ndarray
    plant: np.ndarray  # nearest plant
    pole_gap: np.ndarray  # along-row distance to the nearest trellis pole
    inv_norm: np.ndarray  # 1 / horizontal length of the column's camera ray (turns distance into z-depth)
    sin_incidence: np.ndarray  # sine of the angle between ray and row: grazing rays see more row per pixel
    per_column: int  # layers per column


def _nearest(sorted_keys: np.ndarray, key: np.ndarray) -> np.ndarray:
    index = np.clip(np.searchsorted(sorted_keys, key), 1, len(sorted_keys) - 1)
    left_closer = np.abs(key - sorted_keys[index - 1]) < np.abs(sorted_keys[index] - key)
    return np.where(left_closer, index - 1, index)


def _canopy_texel(a: np.ndarray, z: np.ndarray, row: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    # Each row reads the texture at its own offset, so neighbouring rows do not show the same leaves.
    return (a + row * 37.3) / TEXEL_M, z / TEXEL_M


def _classify(world: World, layers: _Layers, layer: np.ndarray, z: np.ndarray) -> np.ndarray:
    """What each candidate (layer, height) hits: 0 nothing, or CANOPY, WOOD, WIRE."""
    plants, tex, style = world.layout.plants, world.textures, world.layout.style
    plant = layers.plant
    present = plants.present[plant][layer]
    bottom = plants.bottom[plant].astype(np.float32)[layer]
    top = plants.top[plant].astype(np.float32)[layer]
    half_length = plants.half_length[plant].astype(np.float32)[layer]
    a = layers.a[layer]
    along = np.abs(a - plants.a[plant].astype(np.float32)[layer])
    row = layers.row[layer]
    # The leaves' envelope; the field level makes its outline ragged, while trunk and cordon stay put.
    leaf_bottom, leaf_top = bottom, top
    if world.field is not None:
        # The outline depends only on where a column's ray meets a row: computed per layer, not per pixel.
        top_shift, bottom_shift = fld.outline(world.field, layers.a, layers.row)
        leaf_top, leaf_bottom = top + top_shift[layer], bottom + bottom_shift[layer]
    height_share = np.clip((z - leaf_bottom) / (leaf_top - leaf_bottom), 0.0, 1.0)
    envelope = half_length * np.sqrt(np.clip(1.0 - np.abs(2.0 * height_share - 1.0) ** 5, 0.0, 1.0))
    tu, tv = _canopy_texel(a, z, row)
    ragged_edge = envelope * (0.8 + 0.4 * sample(tex.leaves, tu * 0.5, tv * 0.5))
    inside = present & (z > leaf_bottom) & (z < leaf_top) & (along < ragged_edge)
    occupancy = sample(tex.clumps, tu, tv)
    if world.photo is not None and world.photo.leaf_gaps > 0:
        # Offset from the shading's reading of the same texture, so holes are not always at the brightest leaves.
        occupancy = occupancy + np.float32(world.photo.leaf_gaps) * (sample(tex.leaves, tu + 101.0, tv + 57.0) - 0.5)
    canopy = inside & (occupancy < plants.density[plant].astype(np.float32)[layer])
    trunk = present & (along < style.trunk_half_width) & (z < bottom + 0.1)
    cordon = present & (np.abs(z - bottom) < 0.025) & (along < half_length)
    pole = (layers.pole_gap[layer] < geo.POLE_HALF_WIDTH) & (z < style.pole_height)
    wire = np.zeros_like(canopy)
    for wire_height in style.wire_heights:
        wire |= np.abs(z - wire_height) < geo.WIRE_HALF_THICKNESS
    kind = np.where(wire, WIRE, 0)
    kind = np.where(trunk | cordon | pole, WOOD, kind)
    kind = np.where(canopy, CANOPY, kind)
    if world.field is not None:
        above = z - leaf_top
        tested = np.flatnonzero(present & (along < half_length) & (above >= 0) & (above < fld.SHOOT_MAX_M))
        shoot = tested[fld.shoots(world.field, a[tested], above[tested], row[tested]) & (kind[tested] != CANOPY)]
        kind[shoot] = SHOOT
        low = np.flatnonzero(z < fld.WEED_REACH * world.field.weed_height)
        kind[low[fld.weeds(world.field, a[low], z[low], row[low])]] = WEED
    return kind.astype(np.int8)


def _shade_plants(
    world: World, layers: _Layers, layer: np.ndarray, kind: np.ndarray, z: np.ndarray, pose: Pose
) -> np.ndarray:
    look, plants, tex, layout = world.appearance, world.layout.plants, world.textures, world.layout
    a, row, plant = layers.a[layer], layers.row[layer], layers.plant[layer]
    _, sun_across, sun_up = lighting.sun_direction(look)
    # Light on the face turned towards the camera: the robot sees the sunny or the shaded side of a row.
    _, camera_l = layout.to_rows(pose.x, pose.y)
    facing = np.sign(camera_l - layout.row_offsets[row])
    direct = look.sunlight * (0.5 * np.maximum(facing * sun_across, 0.0) + 0.5 * sun_up)
    tu, tv = _canopy_texel(a, z, row)
    fine = sample(tex.leaves, tu, tv)
    # Leaves next to a hole sit deeper in the canopy and get less light.
    depth_in_canopy = np.clip((plants.density[plant] - sample(tex.clumps, tu, tv)) / 0.2, 0.0, 1.0)
    light = (look.ambient + direct * (0.4 + 0.6 * depth_in_canopy)) * (0.6 + 0.6 * fine)
    foliage = np.asarray(look.foliage, np.float32) * plants.tint[plant]
    base = np.where((kind == CANOPY)[:, None], foliage, np.where((kind == WIRE)[:, None], WIRE_GREY, look.wood))
    grain = sample(tex.grain, tu * 2, tv * 2)
    light = np.where(kind == CANOPY, light, (look.ambient + direct) * (0.75 + 0.35 * grain))
    return lighting.haze(base * light[:, None], look, layers.t[layer]).astype(np.float32)


def _shade_ground(world: World, a, across, distance) -> np.ndarray:
    look, tex = world.appearance, world.textures
    grass_noise = sample(tex.ground, a / (4 * GROUND_TEXEL_M), across / (4 * GROUND_TEXEL_M))
    grass = np.clip((look.grass_cover - grass_noise) / 0.08 + 0.5, 0.0, 1.0)
    grain = sample(tex.grain, a / (GROUND_TEXEL_M / 8), across / (GROUND_TEXEL_M / 8))
    soil = np.asarray(look.soil, np.float32) * (0.8 + 0.35 * grain)[:, None]
    green = np.asarray(look.grass, np.float32) * (0.6 + 0.6 * grain)[:, None]
    base = soil * (1.0 - grass[:, None]) + green * grass[:, None]
    # Rows cast a band of shade displaced across the rows by the sun; leaf holes make it dappled.
    _, _, sun_up = lighting.sun_direction(look)
    shade = np.where(lighting.row_shadow(world, a, across), look.shadow_strength, 0.0)
    light = (look.ambient + look.sunlight * sun_up * (1.0 - shade)) * 1.1
    return lighting.haze(base * light[:, None], look, distance).astype(np.float32)


def _shade_sky(look, tex, directions: np.ndarray, elevation_tan: np.ndarray) -> np.ndarray:
    rise = np.clip(elevation_tan / 0.8, 0.0, 1.0) ** 0.6
    zenith, horizon = np.asarray(look.sky_zenith, np.float32), np.asarray(look.sky_horizon, np.float32)
    sky = horizon * (1.0 - rise[:, None]) + zenith * rise[:, None]
    # Clouds on a plane high above: perspective makes them shrink towards the horizon.
    reach = 1.0 / np.maximum(elevation_tan, 0.03)
    cloud = sample(tex.clouds, directions[:, 0] * reach * 40, directions[:, 1] * reach * 40)
    amount = np.clip((cloud - (1.0 - look.cloud_cover)) / 0.15, 0.0, 1.0) * np.clip(elevation_tan / 0.05, 0, 1)
    white = np.float32(0.95) * (0.85 + 0.15 * cloud)
    return (sky * (1.0 - amount[:, None]) + white[:, None] * amount[:, None]).astype(np.float32)
