"""Sun, shade and haze; and the `field` level's shading of leaves, ground, sky and what stands past the rows.

The `clean` renderer uses the first three helpers only. The `field` functions return linear RGB like the
clean ones, for the same pixels, so the renderer can switch per world without changing its geometry.
"""

from __future__ import annotations

import math

import numpy as np

from vinetrain.world import field as fld
from vinetrain.world.noise import sample

CANOPY_TEXEL_M = 0.025  # the clean canopy texture's resolution (render.TEXEL_M)
SKY_GAIN = 2.6  # the sky is this much brighter than the clean world makes it: exposed for leaves, it clips
OVERCAST_SUN, OVERCAST_AMBIENT = 0.15, 1.5  # share of the sun left, and gain of the sky light, under cloud
UNDERSIDE = np.array([0.20, 0.25, 0.17], np.float32)  # pale, felted underside of a vine leaf
SHOOT_TIP = np.array([0.05, 0.05, 0.0], np.float32)  # young shoots are yellower than the leaves
TRACK_HALF_WIDTH = 0.15
TREE_GREEN = np.array([0.05, 0.10, 0.035], np.float32)
HILL_GREEN = np.array([0.14, 0.2, 0.11], np.float32)
WALL, ROOF = np.array([0.55, 0.5, 0.45], np.float32), np.array([0.45, 0.2, 0.15], np.float32)


def sun_direction(look) -> tuple[float, float, float]:
    """Sun direction in the row frame (along, across, up)."""
    elevation, azimuth = math.radians(look.sun_elevation_deg), math.radians(look.sun_azimuth_deg)
    return math.cos(elevation) * math.cos(azimuth), math.cos(elevation) * math.sin(azimuth), math.sin(elevation)


def haze(rgb: np.ndarray, look, distance: np.ndarray) -> np.ndarray:
    weight = np.exp(-distance / look.haze_distance)[:, None]
    return rgb * weight + np.asarray(look.sky_horizon, np.float32) * (1.0 - weight)


def nearest_row(layout, across: np.ndarray) -> np.ndarray:
    """Index of the row centre line nearest to each l (rows are evenly spaced up to a few centimetres)."""
    first = layout.row_offsets[0]
    return np.clip(np.rint((across - first) / layout.spacing), 0, layout.n_rows - 1).astype(np.int32)


def row_shadow(world, a: np.ndarray, across: np.ndarray) -> np.ndarray:
    """Ground points in a row's shadow: a band displaced across the rows by the sun, dappled by leaf holes."""
    look, tex, layout = world.appearance, world.textures, world.layout
    sun_along, sun_across, sun_up = sun_direction(look)
    cot = 1.0 / max(sun_up, 0.05)
    mean_bottom, mean_top = np.mean(look.canopy_bottom), np.mean(look.canopy_top)
    centre = -sun_across * cot * (mean_bottom + mean_top) / 2
    half = abs(sun_across) * cot * (mean_top - mean_bottom) / 2 + np.mean(look.canopy_thickness) / 2
    in_band = np.abs(across - centre - layout.row_offsets[nearest_row(layout, across - centre)]) < half
    dapple = sample(tex.clumps, (a - sun_along * cot * mean_top) / CANOPY_TEXEL_M / 4,
                    across / CANOPY_TEXEL_M / 4) < 0.75
    return in_band & dapple


def clump_share(world, a: np.ndarray, z: np.ndarray, row: np.ndarray, plant: np.ndarray) -> np.ndarray:
    """1 inside a leaf clump, falling to 0 at the rim of a hole, where leaves sit deeper in the canopy."""
    density = world.layout.plants.density[plant].astype(np.float32)
    texel = sample(world.textures.clumps, (a + row * 37.3) / CANOPY_TEXEL_M, z / CANOPY_TEXEL_M)
    return np.clip((density - texel) / 0.2, 0.0, 1.0)


def _light(world) -> tuple[float, float]:
    """(sunlight, ambient) of a field site: hard sun with deeper shade, or overcast."""
    look, scene = world.appearance, world.field
    if scene.overcast:
        return look.sunlight * OVERCAST_SUN, look.ambient * OVERCAST_AMBIENT
    return look.sunlight * 1.15, look.ambient * 0.75


def _leaves(scene: fld.FieldScene, u: np.ndarray, v: np.ndarray, footprint: np.ndarray) -> np.ndarray:
    """Leaf texture at leaf texels (u, v), from the mip level whose texels match a pixel's footprint."""
    level = np.clip(np.floor(np.log2(np.maximum(footprint, 1.0))), 0, fld.LEAF_MIPS - 1).astype(np.int8)
    out = np.empty((len(u), 3), np.float32)
    for index, mip in enumerate(scene.leaf_mips):
        chosen = np.flatnonzero(level == index)
        scale = np.float32(0.5**index)
        out[chosen] = sample(mip, u[chosen] * scale, v[chosen] * scale)
    return out


def shade_plants(world, pose, a, row, plant, z, distance, is_canopy, is_shoot, is_weed, is_wire, footprint_m):
    """Field shading of everything on a row: leaves, shoots, weeds at the foot, wood and wire.

    `distance` is the horizontal distance to the hit and `footprint_m` the length of row a pixel covers, which
    picks the leaf texture's level of detail.
    """
    look, scene, plants, tex, layout = world.appearance, world.field, world.layout.plants, world.textures, world.layout
    sun_along, sun_across, sun_up = sun_direction(look)
    sunlight, ambient = _light(world)
    _, camera_l = layout.to_rows(pose.x, pose.y)
    facing = np.sign(camera_l - layout.row_offsets[row])
    toward = facing * sun_across
    bottom, top = plants.bottom[plant].astype(np.float32), plants.top[plant].astype(np.float32)
    tu, tv = (a + row * 37.3) / CANOPY_TEXEL_M, z / CANOPY_TEXEL_M
    clumped = clump_share(world, a, z, row, plant)

    # Sun on the face the camera sees. A face turned to the sun is shaded below the line that the row across
    # the corridor casts on it, except through that row's holes; a face turned away gets sun over the top only.
    gap = layout.spacing - plants.thickness[plant]
    rise = gap * sun_up / max(abs(sun_across), 0.05)
    shift = gap * sun_along / max(abs(sun_across), 0.05)
    neighbour_top = np.float32(np.mean(look.canopy_top)) + 0.1 * (sample(tex.leaves, tu * 0.2, row * 11.0) - 0.5)
    neighbour_bottom = np.float32(np.mean(look.canopy_bottom))
    in_shadow = (z + rise < neighbour_top) & (z + rise > neighbour_bottom)
    through_hole = sample(tex.clumps, tu + shift / CANOPY_TEXEL_M + 91.0, (z + rise) / CANOPY_TEXEL_M) > 0.75
    sunlit = np.where(toward > 0, ~in_shadow | through_hole, z > top - 0.12).astype(np.float32)
    direct = sunlight * (0.5 * np.abs(toward) + 0.5 * sun_up) * sunlit

    leaf = _leaves(scene, (a + row * 37.3) / fld.LEAF_TEXEL_M, z / fld.LEAF_TEXEL_M,
                   footprint_m / fld.LEAF_TEXEL_M)
    response, underside, glint = leaf[:, 0], leaf[:, 1], leaf[:, 2]
    # The canopy's underside and inside get little sky light.
    low = np.clip((z - bottom) / 0.4, 0.3, 1.0)
    sky_light = ambient * (0.55 + 0.45 * clumped) * low * (0.25 + 0.75 * response)
    light = sky_light + direct * response * (0.5 + 0.5 * clumped)
    if world.photo is not None:
        light = light * np.float32(world.photo.leaf_light)
    foliage = np.asarray(look.foliage, np.float32) * plants.tint[plant]
    leaf_colour = foliage * (1.0 - 0.6 * underside[:, None]) + UNDERSIDE * (0.6 * underside[:, None])
    leaf_colour = np.where(is_shoot[:, None], foliage * 1.15 + SHOOT_TIP, leaf_colour)
    colour = leaf_colour * light[:, None] + (0.6 * glint * direct)[:, None]

    grass = _grass_colour(look, scene)
    # Blades shade each other towards the ground.
    weed_light = (ambient + sunlight * sun_up * response) * np.clip(z / max(scene.weed_height, 0.05), 0.3, 1.0)
    colour = np.where(is_weed[:, None], grass * (weed_light * (0.5 + 0.4 * response))[:, None], colour)
    grain = sample(tex.grain, tu * 2, tv * 2)
    wood = np.where(is_wire[:, None], np.float32(0.5), np.asarray(look.wood, np.float32))
    wood = wood * ((ambient + direct + sunlight * 0.2) * (0.75 + 0.35 * grain))[:, None]
    colour = np.where((is_canopy | is_weed)[:, None], colour, wood)
    return haze(colour, look, distance).astype(np.float32)


def _grass_colour(look, scene) -> np.ndarray:
    green = scene.cover_green
    return np.asarray(look.grass, np.float32) * (1 - green) + np.asarray(look.foliage, np.float32) * (1.1 * green)


def shade_ground(world, a: np.ndarray, across: np.ndarray, distance: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Field ground: grass thicker at the row foot, bare tyre tracks, puddles in them. Returns (rgb, puddle)."""
    look, scene, tex, layout = world.appearance, world.field, world.textures, world.layout
    sunlight, ambient = _light(world)
    _, _, sun_up = sun_direction(look)
    row_distance = np.abs(across - layout.row_offsets[nearest_row(layout, across)])
    near_row = np.clip(1.0 - row_distance / 0.6, 0.0, 1.0) * scene.weed_height
    first = layout.row_offsets[0]
    corridor_centre = first + (np.floor((across - first) / layout.spacing) + 0.5) * layout.spacing
    wobble = 0.04 * np.sin(a / 6.0)
    track = np.abs(np.abs(across - corridor_centre) - scene.track_offset - wobble) < TRACK_HALF_WIDTH
    grass_noise = sample(tex.ground, a / 0.12, across / 0.12)
    cover = np.clip((look.grass_cover + near_row - grass_noise) / 0.08 + 0.5, 0.0, 1.0)
    cover = np.where(track, cover * 0.1, cover)
    grain = sample(tex.grain, a / 0.00375, across / 0.00375)
    soil = np.asarray(look.soil, np.float32) * ((0.8 + 0.35 * grain) * np.where(track, 0.75, 1.0))[:, None]
    green = _grass_colour(look, scene) * (0.5 + 0.8 * grain)[:, None]
    base = soil * (1.0 - cover[:, None]) + green * cover[:, None]
    shade = np.where(row_shadow(world, a, across), 0.85, 0.0)
    light = (ambient + sunlight * sun_up * (1.0 - shade)) * 1.1
    colour = base * light[:, None]
    # Puddles a metre or two long where the tracks dip (the ground texture at 5 cm a texel).
    puddle = track & (sample(tex.ground, a / 0.05 + 77.0, across / 0.05) < scene.puddle_share)
    # Still water mirrors the bright sky near the horizon, dimmed by the muddy bottom.
    reflection = np.asarray(look.sky_horizon, np.float32) * 0.25 * SKY_GAIN + soil * 0.2
    colour = np.where(puddle[:, None], reflection, colour)
    return haze(colour, look, distance).astype(np.float32), puddle


def shade_sky(world, clean_sky: np.ndarray, directions: np.ndarray, elevation_tan: np.ndarray) -> np.ndarray:
    """Field sky: brighter than the leaves by far (it clips), grey when overcast; hills, trees and buildings below."""
    look, scene, tex = world.appearance, world.field, world.textures
    sky = clean_sky * SKY_GAIN
    if scene.overcast:
        sky = sky * 0.3 + np.float32(0.95 * SKY_GAIN * 0.7)
    azimuth = np.arctan2(directions[:, 1], directions[:, 0])
    index = (np.floor(azimuth / (2 * np.pi) * fld.SKYLINE_BINS).astype(np.int64)) % fld.SKYLINE_BINS
    height = scene.skyline_tan[index]
    kind = scene.skyline_kind[index]
    solid = np.flatnonzero(elevation_tan < height)
    if len(solid) == 0:
        return sky
    kind, height, elevation = kind[solid], height[solid], elevation_tan[solid]
    texture = sample(tex.leaves, azimuth[solid] * 900.0, elevation * 900.0)
    sunlight, ambient = _light(world)
    trees = TREE_GREEN if scene.tree_colour is None else scene.tree_colour
    colour = np.where((kind == fld.TREES)[:, None], trees * (0.6 + 0.8 * texture)[:, None], HILL_GREEN)
    building = np.where((elevation > 0.75 * height)[:, None], ROOF, WALL)
    colour = np.where((kind == fld.BUILDINGS)[:, None], building, colour)
    colour = colour * np.float32(ambient + 0.5 * sunlight)
    sky[solid] = haze(colour, look, scene.skyline_distance[index[solid]])
    return sky
