"""The `field` realism level: what footage has and the `clean` world leaves out.

A FieldScene holds one site's extra parameters and textures; the functions here add the extra geometry (ragged
canopy outline, shoots, weeds at the row foot) that the renderer's depth test and true mask then see, so the
mask stays exactly what is canopy in the geometry. Light, ground and backdrop shading is in `lighting`, the
camera's faults in `sensor`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, get_args

import cv2
import numpy as np

from vinetrain.core.config import one_of
from vinetrain.world.noise import leaf_cells, periodic_noise_1d, sample, tileable_noise

# How the world looks, the one declaration of the choice (photo: vinetrain.world.photo, field plus real rows' look)
Realism = Literal["clean", "field", "photo"]
REALISM: tuple[Realism, ...] = get_args(Realism)

LEAF_TEXTURE = 512
LEAF_TEXEL_M = 0.01  # 40 leaves across 5.12 m: vine leaves about 13 cm wide
LEAF_MIPS = 6  # levels of the leaf texture, halving each time: far canopy blends leaves instead of aliasing
OUTLINE_TEXEL_M = 0.01  # leaf-lobe bumps of the canopy's outline
OUTLINE_AMPLITUDE_M = 0.12
HANGING_M = 0.12  # leaves hanging below the cordon
SHOOT_TEXEL_M = 0.02
SHOOT_THRESHOLD = 0.62  # noise peaks above this are shoots, a few per metre of row
SHOOT_MAX_M = 0.35
SHOOT_LEAN = 0.6  # horizontal lean per metre of shoot height
WEED_REACH = 1.4  # the tallest blades, in weed heights
BLADE_TEXEL_M = 0.0015  # blades about a centimetre wide
MAX_HEIGHT_M = 2.3  # above canopy top + outline + shoots: what the candidate pixels of a row must span
SKYLINE_BINS = 4096
HILLS, TREES, BUILDINGS = 0, 1, 2

# The two paper sites keep their described character; random sites draw these.
PRESET_FIELD = {
    "grugliasco": {"weed_height": 0.35, "cover_green": 0.5, "puddle_share": 0.08, "overcast": False},
    "baone": {"weed_height": 0.15, "cover_green": 0.1, "puddle_share": 0.0, "overcast": False},
}


def check_realism(source: str, realism: str) -> None:
    one_of(source, "realism", realism, REALISM)


@dataclass(frozen=True)
class FieldScene:
    overcast: bool  # diffuse light: no hard shadows, no glints, no glare
    weed_height: float  # tallest weeds at the row foot, metres
    cover_green: float  # 0: grass of the site's colour, 1: a cover crop as green as the leaves
    puddle_share: float  # share of the tyre tracks under water
    track_offset: float  # tyre tracks this far either side of each corridor's midline
    depth_noise: float  # c of the depth noise std c * z^2, 1/m
    exposure_drift: tuple[np.ndarray, np.ndarray, np.ndarray]  # log-gain sines along the row: amplitude, period, phase
    leaf_mips: tuple[np.ndarray, ...]  # (S, S, 3): light response, underside, glint
    outline: np.ndarray  # noise for the ragged outline, shoots' and weeds' patches
    strands: np.ndarray  # noise for shoots and grass blades
    skyline_tan: np.ndarray  # (SKYLINE_BINS,) tangent of the elevation of what stands on the horizon
    skyline_kind: np.ndarray  # HILLS, TREES or BUILDINGS per bin
    skyline_distance: np.ndarray  # metres, for haze
    tree_colour: np.ndarray | None = None  # linear RGB of the tree lines (None: lighting.TREE_GREEN)


def make_field(rng: np.random.Generator, site: str) -> FieldScene:
    preset = PRESET_FIELD.get(site)
    drawn = {
        "weed_height": float(rng.uniform(0.05, 0.5)),
        "cover_green": float(rng.uniform(0.0, 1.0)),
        "puddle_share": float(rng.choice([0.0, rng.uniform(0.05, 0.2)])),
        "overcast": bool(rng.random() < 0.25),
    }
    params = preset or drawn
    value, centre, border = leaf_cells(rng, LEAF_TEXTURE, LEAF_TEXTURE // 13)
    tilt = np.float32(0.3) + np.float32(1.0) * value  # each leaf's angle to the sun
    # Leaves darken towards their border, where the next leaf overlaps and shades them.
    light = tilt * (0.7 + 0.3 * np.clip(border / 0.12, 0.0, 1.0)) * (1.05 - 0.2 * centre)
    underside = ((value * 7.0) % 1.0 < 0.14).astype(np.float32)  # leaves turned over by wind or growth
    glint = (((value * 13.0) % 1.0 > 0.9) * np.clip(1.0 - centre / 0.35, 0.0, 1.0)).astype(np.float32)
    leaf = np.stack([light, underside, glint], axis=2).astype(np.float32)
    mips: list[np.ndarray] = [leaf]
    for _ in range(LEAF_MIPS - 1):
        mips.append(cv2.resize(mips[-1], None, fx=0.5, fy=0.5, interpolation=cv2.INTER_AREA))
    tan, kind, distance = _skyline(rng)
    return FieldScene(
        overcast=bool(params["overcast"]),
        weed_height=params["weed_height"],
        cover_green=params["cover_green"],
        puddle_share=params["puddle_share"],
        track_offset=float(rng.uniform(0.5, 0.65)),
        depth_noise=float(rng.uniform(0.0015, 0.003)),
        exposure_drift=(rng.uniform(0.04, 0.12, 2), rng.uniform(15.0, 60.0, 2), rng.uniform(0, 2 * np.pi, 2)),
        leaf_mips=tuple(mips),
        outline=tileable_noise(rng, 256, (64, 128), (0.65, 0.35)),
        strands=tileable_noise(rng, 256, (32, 64), (0.75, 0.25)),
        skyline_tan=tan,
        skyline_kind=kind,
        skyline_distance=distance,
    )


def _skyline(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hills all round, tree lines and hedges in patches, a few farm buildings: what stands past the rows."""
    hills = 0.008 + 0.035 * periodic_noise_1d(rng, SKYLINE_BINS, (6, 17), (0.7, 0.3))
    crowns = periodic_noise_1d(rng, SKYLINE_BINS, (300, 900), (0.6, 0.4))
    patches = periodic_noise_1d(rng, SKYLINE_BINS, (12, 40), (0.6, 0.4))
    trees = np.where(patches > 0.45, (0.03 + 0.09 * patches) * (0.75 + 0.25 * crowns), 0.0)
    tan = np.maximum(hills, trees)
    kind = np.where(trees > hills, TREES, HILLS)
    distance = np.where(kind == TREES, 120.0 + 200.0 * (1.0 - patches), 1500.0)
    for _ in range(int(rng.integers(0, 4))):
        start = int(rng.integers(SKYLINE_BINS))
        span = np.arange(start, start + int(rng.integers(8, 50))) % SKYLINE_BINS
        height = rng.uniform(0.02, 0.06)
        tan[span] = np.maximum(tan[span], height)
        kind[span] = np.where(tan[span] <= height, BUILDINGS, kind[span])
        distance[span] = np.where(kind[span] == BUILDINGS, rng.uniform(100.0, 300.0), distance[span])
    return tan.astype(np.float32), kind.astype(np.int8), distance.astype(np.float32)


def outline(scene: FieldScene, a: np.ndarray, row: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Shifts of the canopy's top (up or down, by leaf-sized lobes) and bottom (hanging leaves, down)."""
    u = a / OUTLINE_TEXEL_M
    top = OUTLINE_AMPLITUDE_M * (sample(scene.outline, u, row * 41.0) - 0.5)
    bottom = -HANGING_M * sample(scene.outline, u, row * 41.0 + 97.0) ** 2
    return top.astype(np.float32), bottom.astype(np.float32)


def shoots(scene: FieldScene, a: np.ndarray, above: np.ndarray, row: np.ndarray) -> np.ndarray:
    """Shoots standing out of the canopy top: leaning spikes that taper, since the noise peak narrows with height.

    A point `above` metres over the leaves' top is on a shoot when the shoot noise, read where the leaning
    shoot started, reaches the threshold plus that height's share of the tallest shoot.
    """
    lean = a - SHOOT_LEAN * above
    peak = sample(scene.strands, lean / SHOOT_TEXEL_M, row * 23.0)
    return (peak > SHOOT_THRESHOLD + (1.0 - SHOOT_THRESHOLD) * above / SHOOT_MAX_M)


def weeds(scene: FieldScene, a: np.ndarray, z: np.ndarray, row: np.ndarray) -> np.ndarray:
    """Grass blades and weeds growing up the row's foot, in patches, in front of trunks and the lowest leaves."""
    patch = sample(scene.outline, a / 0.2, row * 13.0 + 50.0)
    blade = sample(scene.strands, (a - 0.3 * z) / BLADE_TEXEL_M, row * 31.0 + 7.0)
    blade_height = scene.weed_height * (WEED_REACH - 1.0 + patch) * np.clip((blade - 0.3) / 0.7, 0.0, 1.0)
    return z < blade_height


def exposure_drift(scene: FieldScene, a: float) -> float:
    """Slow auto-exposure drift along a drive (clouds passing, the AE loop hunting): a gain near 1."""
    amplitude, period, phase = scene.exposure_drift
    return float(np.exp(np.sum(amplitude * np.sin(2 * np.pi * a / period + phase))))
