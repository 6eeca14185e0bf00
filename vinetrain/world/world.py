"""A World bundles one site's row layout, its appearance, the camera and the textures rendered from it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vinetrain.world.appearance import Appearance, site_appearance, site_seed
from vinetrain.world.camera import Camera
from vinetrain.world.field import FieldScene, check_realism, make_field
from vinetrain.world.geometry import Layout, make_layout
from vinetrain.world.noise import tileable_noise
from vinetrain.world.overhead import DEFAULT_ROWS, layout_geometry
from vinetrain.world.photo import PhotoScene, make_photo, photo_appearance, photo_camera, photo_skyline

TEXTURE_SIZE = 256


@dataclass(frozen=True)
class Textures:
    clumps: np.ndarray  # leaf clumps and holes in the canopy
    leaves: np.ndarray  # fine leaf-scale brightness
    ground: np.ndarray  # grass patches
    grain: np.ndarray  # fine soil and bark grain
    clouds: np.ndarray


@dataclass(frozen=True)
class World:
    name: str
    layout: Layout
    appearance: Appearance
    camera: Camera
    textures: Textures
    field: FieldScene | None = None  # the `field` realism level's extras; None renders the `clean` world
    photo: PhotoScene | None = None  # the `photo` level's extras (on top of `field`'s)

    @property
    def realism(self) -> str:
        return "clean" if self.field is None else "field" if self.photo is None else "photo"


def make_world(
    site: str = "grugliasco",
    seed: int = 0,
    curve_radius: float | None = None,
    camera: Camera | None = None,
    appearance: Appearance | None = None,
    n_rows: int | None = None,
    length: float = 120.0,
    realism: str = "clean",
    layout: str = "vsp",
) -> World:
    """The world of `site` (a preset name, or any name for a random site drawn from (name, seed)).

    `n_rows` rows (unset: the layout's default, 12 for vsp) of `length` metres; the robot's corridors lie between
    them. `realism` "clean" is the plain world; "field" adds what footage has (docs/synthetic.md): same rows,
    same plants, harder to see; "photo" adds to field the camera, lens and plants of real rows' footage
    (vinetrain.world.photo): a camera drawn per site unless `camera` is given. `layout` is vsp (open rows),
    pergola or orchard (the canopy closes overhead; vinetrain.world.overhead): the site keeps its colours and
    light, the layout brings its row geometry.
    """
    check_realism("world", realism)
    # The photo level draws its camera and plants from a stream of its own, so clean and field stay the same.
    photo_rng = np.random.default_rng(site_seed(site, seed) ^ 0x9407)
    if realism == "photo":
        appearance = appearance or photo_appearance(photo_rng, site_appearance(site, seed))
        camera = camera or photo_camera(photo_rng)
    appearance = appearance or site_appearance(site, seed)
    # The layout's geometry draws from its own stream, so the vsp world stays the same.
    appearance, style, over = layout_geometry(layout, appearance, np.random.default_rng(site_seed(site, seed) ^ 0xA1B0))
    rng = np.random.default_rng(site_seed(site, seed) ^ 0x5EED)
    rows = make_layout(
        rng,
        spacing=appearance.row_spacing,
        plant_spacing=appearance.plant_spacing,
        canopy_bottom=appearance.canopy_bottom,
        canopy_top=appearance.canopy_top,
        canopy_thickness=appearance.canopy_thickness,
        canopy_density=appearance.canopy_density,
        tint_variation=appearance.foliage_variation,
        missing_share=appearance.missing_plants,
        n_rows=DEFAULT_ROWS[layout] if n_rows is None else n_rows,
        length=length,
        curve_radius=curve_radius,
        style=style,
        overhead=over,
    )
    textures = Textures(
        clumps=tileable_noise(rng, TEXTURE_SIZE, (8, 16, 32), (0.5, 0.3, 0.2)),
        leaves=tileable_noise(rng, TEXTURE_SIZE, (64, 128), (0.5, 0.5)),
        ground=tileable_noise(rng, TEXTURE_SIZE, (8, 16, 32), (0.55, 0.3, 0.15)),
        grain=tileable_noise(rng, TEXTURE_SIZE, (64, 256), (0.5, 0.5)),
        clouds=tileable_noise(rng, TEXTURE_SIZE, (4, 8, 16, 32), (0.45, 0.3, 0.15, 0.1)),
    )
    # The field extras draw from their own stream, so the clean world stays the same.
    scene = make_field(np.random.default_rng(site_seed(site, seed) ^ 0xF1E1D), site) if realism != "clean" else None
    photo = None
    if realism == "photo":
        assert scene is not None  # the photo level is the field level and more
        scene, photo = photo_skyline(photo_rng, scene), make_photo(photo_rng)
    return World(name=site, layout=rows, appearance=appearance, camera=camera or Camera(), textures=textures,
                 field=scene, photo=photo)
