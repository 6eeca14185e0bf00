"""How a vineyard site looks and is laid out: two presets modelled on the paper's sites, and random sites.

Colours are linear RGB in [0, 1]. A random site is drawn from ranges wide enough to make a network trained on
one site meet new foliage, soil, light and geometry on another, as the paper's cross-site test does.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

from vinetrain.core import paper

Range = tuple[float, float]
RGB = tuple[float, float, float]


@dataclass(frozen=True)
class Appearance:
    # Geometry of the site.
    row_spacing: float = 1.85
    plant_spacing: Range = paper.PLANT_SPACING_M
    canopy_bottom: Range = (0.4, 0.65)
    canopy_top: Range = (1.45, 1.85)
    canopy_thickness: Range = (0.3, 0.55)
    canopy_density: Range = (0.62, 0.8)
    missing_plants: float = 0.04
    # Colours and light.
    foliage: RGB = (0.16, 0.36, 0.08)
    foliage_variation: float = 0.15
    wood: RGB = (0.30, 0.21, 0.13)
    soil: RGB = (0.42, 0.32, 0.22)
    grass: RGB = (0.30, 0.42, 0.14)
    grass_cover: float = 0.45
    sky_zenith: RGB = (0.30, 0.50, 0.85)
    sky_horizon: RGB = (0.75, 0.83, 0.92)
    cloud_cover: float = 0.3
    sun_elevation_deg: float = 55.0
    sun_azimuth_deg: float = 30.0  # relative to the row direction
    sunlight: float = 1.0
    ambient: float = 0.45
    shadow_strength: float = 0.45
    haze_distance: float = 120.0
    # Sensor.
    exposure: float = 0.8
    noise_sigma: float = 0.012
    motion_blur_px: float = 1.5  # at 640 px wide; scaled with the image width


PRESETS: dict[str, Appearance] = {
    # Grugliasco (Piedmont): dense, dark canopy over brown soil with patchy grass, high summer sun.
    "grugliasco": Appearance(
        row_spacing=1.8,
        canopy_density=(0.66, 0.82),
        foliage=(0.13, 0.33, 0.07),
        soil=(0.40, 0.30, 0.21),
        grass=(0.28, 0.40, 0.13),
        grass_cover=0.5,
        cloud_cover=0.15,
        sun_elevation_deg=60.0,
        sun_azimuth_deg=25.0,
    ),
    # Valle San Giorgio di Baone (Veneto): lighter yellow-green leaves, pale dry soil, lower afternoon sun, haze.
    "baone": Appearance(
        row_spacing=1.95,
        canopy_density=(0.58, 0.78),
        canopy_top=(1.4, 1.75),
        foliage=(0.22, 0.40, 0.09),
        soil=(0.55, 0.46, 0.34),
        grass=(0.42, 0.45, 0.20),
        grass_cover=0.3,
        cloud_cover=0.45,
        sun_elevation_deg=38.0,
        sun_azimuth_deg=-60.0,
        sunlight=0.9,
        ambient=0.5,
        haze_distance=80.0,
        exposure=0.85,
    ),
}


def _jitter_rgb(rng: np.random.Generator, base: RGB, spread: float) -> RGB:
    red, green, blue = (float(np.clip(c * rng.uniform(1 - spread, 1 + spread), 0.0, 1.0)) for c in base)
    return red, green, blue


def random_appearance(rng: np.random.Generator) -> Appearance:
    """A random but plausible site: green foliage, earth-coloured soil, daylight."""
    low_bottom = rng.uniform(0.35, 0.6)
    low_top = rng.uniform(1.35, 1.7)
    low_density = rng.uniform(0.55, 0.7)
    return Appearance(
        row_spacing=float(rng.uniform(*paper.ROW_SPACING_M)),
        canopy_bottom=(low_bottom, low_bottom + 0.25),
        canopy_top=(low_top, low_top + 0.35),
        canopy_density=(low_density, low_density + 0.15),
        missing_plants=float(rng.uniform(0.0, 0.08)),
        foliage=_jitter_rgb(rng, (0.17, 0.37, 0.08), 0.3),
        foliage_variation=float(rng.uniform(0.08, 0.2)),
        soil=_jitter_rgb(rng, (0.45, 0.36, 0.26), 0.3),
        grass=_jitter_rgb(rng, (0.32, 0.42, 0.15), 0.25),
        grass_cover=float(rng.uniform(0.1, 0.7)),
        sky_zenith=_jitter_rgb(rng, (0.30, 0.50, 0.85), 0.15),
        cloud_cover=float(rng.uniform(0.0, 0.7)),
        sun_elevation_deg=float(rng.uniform(25.0, 70.0)),
        sun_azimuth_deg=float(rng.uniform(-180.0, 180.0)),
        sunlight=float(rng.uniform(0.7, 1.1)),
        ambient=float(rng.uniform(0.35, 0.6)),
        haze_distance=float(rng.uniform(60.0, 200.0)),
        exposure=float(rng.uniform(0.7, 0.95)),
        noise_sigma=float(rng.uniform(0.005, 0.025)),
        motion_blur_px=float(rng.uniform(0.0, 3.0)),
    )


def site_seed(site: str, seed: int) -> int:
    """A seed for one site's world: stable across runs and Python versions (no salted `hash`)."""
    digest = hashlib.sha256(f"{site}\0{seed}".encode()).digest()
    return int.from_bytes(digest[:8], "little")


def site_appearance(site: str, seed: int) -> Appearance:
    """The preset of that name, or a random site drawn from (name, seed) for any other name."""
    if site in PRESETS:
        return PRESETS[site]
    return random_appearance(np.random.default_rng(site_seed(site, seed)))
