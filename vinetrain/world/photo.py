"""The `photo` realism level: rows as footage of real vineyards shows them, on top of everything `field` adds.

`clean` and `field` keep the paper's robot camera (a RealSense at 0.35 m, 69 deg wide) and a summer hedge from
0.4-0.65 m to 1.4-1.85 m: from there the canopy fills the top half of the frame like an alley of trees. Footage
from rows (the paper's own data set among them) is mostly shot from 0.6-1.5 m, often by hand, through wide-angle
lenses with visible barrel distortion; the canopy is a band that starts at the cordon wire (0.6-1.1 m) and
converges on the horizon, over trunks, posts and wires that are background, with sky, tree lines and hedges past
the rows (green that is not canopy) and grass between the rows. Vines go through the season from bare canes to
a full hedge, so each site draws its growth stage. All of it is drawn per site from its own random stream, so
`clean` and `field` stay as they were.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import cv2
import numpy as np

from vinetrain.core import paper
from vinetrain.world.appearance import Appearance
from vinetrain.world.camera import Camera, Pose
from vinetrain.world.field import TREES, FieldScene
from vinetrain.world.lighting import TREE_GREEN

# Lens and pose of the cameras that film rows: action cameras, phones and wide RGB-D lenses, by hand or on a rover.
HFOV_DEG = (80.0, 125.0)
ASPECTS = (0.5625, 0.75)  # 16:9 and 4:3 sensors: vertical over horizontal tan of the half field of view
HEIGHT_M = (0.6, 1.5)
TILT_DEG = (-10.0, 6.0)  # negative: looking up
DISTORTION = (0.05, 0.4)
VIGNETTING = (0.0, 0.45)
# Hand-held footage is shot walking beside one row rather than down the corridor's middle: each drive keeps to a
# line up to this share of the way from the middle to the canopy's face, either side.
WALKING_LINE = 0.6
# Growth stage 0 (bare canes, first leaves) to 1 (a full summer hedge).
CORDON_M = (0.6, 1.1)
CANOPY_HEIGHT_M = (0.2, 0.85)  # above the cordon, from stage 0 (bare canes) to 1 (a topped hedge)
DENSITY = (0.2, 0.72)
THICKNESS_M = (0.12, 0.5)
SPRING_GREEN = (0.30, 0.50, 0.10)
SUMMER_GREEN = (0.13, 0.33, 0.07)
# Tree lines and hedges 15-80 m past the rows (near enough to stay green through the haze), 1.5-5 times the field
# level's elevation, and as bright and as green as sunlit crowns (1-3x the field level's dark TREE_GREEN): green
# that is not canopy, so that colour alone cannot tell the two apart.
TREE_GAIN = (1.5, 5.0)
TREE_DISTANCE_M = (15.0, 80.0)
TREE_BRIGHTNESS = (1.0, 3.0)
# Young leaves against the sky glow (they let light through): foliage up to half again as bright as its colour.
BACKLIGHT = (0.8, 1.5)
# Light the leaves send to the camera against the field level's shading, which makes a canopy darker than the
# ground below it: sunlit and translucent young leaves in footage are as bright as sunlit grass or brighter, a
# dense hedge in shade darker. Drawn per site, so that brightness alone cannot tell canopy from ground.
LEAF_LIGHT = (0.9, 2.2)
# Young shoots in footage are a speckle of single leaves with sky between them, not walls with clump-sized holes:
# a leaf-scale noise (5-10 cm) of this per-site weight is added to the clumps' before the density cuts it.
LEAF_GAPS = (0.0, 2.0)


@dataclass(frozen=True)
class PhotoScene:
    """What the photo level adds to a site besides its camera and plants: the shadow of whoever carries the camera."""

    shadow_strength: float  # share of light the carrier's shadow takes from the ground; 0: no shadow
    shadow_centre: float  # across the image, in half-widths from the centre
    shadow_width: float  # half-width of the body, in image widths
    shadow_reach: float  # how far up the image the shadow reaches, in image heights
    leaf_light: float = 1.0  # gain on the light from the leaves (LEAF_LIGHT); 1: the field level's
    leaf_gaps: float = 0.0  # weight of the leaf-scale holes (LEAF_GAPS); 0: the clumps' holes alone


def photo_camera(rng: np.random.Generator) -> Camera:
    hfov = float(rng.uniform(*HFOV_DEG))
    aspect = float(rng.choice(ASPECTS))
    vfov = math.degrees(2 * math.atan(math.tan(math.radians(hfov) / 2) * aspect))
    return Camera(hfov_deg=hfov, vfov_deg=vfov, height=float(rng.uniform(*HEIGHT_M)),
                  tilt_deg=float(rng.uniform(*TILT_DEG)), max_range=paper.DEPTH_MAX_RANGE_M,
                  distortion=float(rng.uniform(*DISTORTION)), vignetting=float(rng.uniform(*VIGNETTING)))


def walking_line(rng: np.random.Generator, spacing: float, canopy_thickness: float) -> float:
    """Lateral offset of a drive's line from the corridor's middle, metres, to either side."""
    to_face = max(0.0, (spacing - canopy_thickness) / 2)
    return float(rng.uniform(-WALKING_LINE, WALKING_LINE)) * to_face


def _between(low_high: tuple[float, float], share: float) -> float:
    return low_high[0] + (low_high[1] - low_high[0]) * share


def photo_appearance(rng: np.random.Generator, site: Appearance) -> Appearance:
    """The site's colours and light with the plants of a growth stage drawn for it."""
    stage = float(rng.uniform(0.0, 1.0))
    cordon = float(rng.uniform(*CORDON_M))
    height = _between(CANOPY_HEIGHT_M, stage) * float(rng.uniform(0.85, 1.15))
    density = _between(DENSITY, stage) * float(rng.uniform(0.85, 1.1))
    thickness = _between(THICKNESS_M, stage)
    season = np.asarray(SPRING_GREEN) * (1 - stage) + np.asarray(SUMMER_GREEN) * stage
    glow = float(rng.uniform(*BACKLIGHT))
    red, green, blue = (float(np.clip(c * glow * rng.uniform(0.8, 1.2), 0.0, 1.0)) for c in season)
    return dataclasses.replace(
        site,
        canopy_bottom=(cordon, cordon + 0.08),
        canopy_top=(cordon + height, cordon + height + 0.15),
        canopy_density=(density, min(0.95, density + 0.15)),
        canopy_thickness=(thickness, thickness + 0.15),
        foliage=(red, green, blue),
        grass_cover=float(rng.uniform(0.3, 1.0)),
    )


def photo_skyline(rng: np.random.Generator, scene: FieldScene) -> FieldScene:
    """The field level's skyline with its tree lines nearer and taller: the hedges and trees around a vineyard."""
    trees = scene.skyline_kind == TREES
    gain = np.float32(rng.uniform(*TREE_GAIN))
    distance = np.float32(rng.uniform(*TREE_DISTANCE_M))
    colour = TREE_GREEN * np.float32(rng.uniform(*TREE_BRIGHTNESS)) * rng.uniform(0.8, 1.2, 3).astype(np.float32)
    return dataclasses.replace(
        scene,
        skyline_tan=np.where(trees, scene.skyline_tan * gain, scene.skyline_tan).astype(np.float32),
        skyline_distance=np.where(trees, distance, scene.skyline_distance).astype(np.float32),
        tree_colour=colour.astype(np.float32),
    )


def make_photo(rng: np.random.Generator) -> PhotoScene:
    shadow = rng.random() < 0.5
    return PhotoScene(shadow_strength=float(rng.uniform(0.3, 0.6)) if shadow else 0.0,
                      shadow_centre=float(rng.uniform(-0.5, 0.5)), shadow_width=float(rng.uniform(0.06, 0.14)),
                      shadow_reach=float(rng.uniform(0.12, 0.35)), leaf_light=float(rng.uniform(*LEAF_LIGHT)),
                      leaf_gaps=float(rng.uniform(*LEAF_GAPS)))


def carrier_shadow(rgb: np.ndarray, mask: np.ndarray, scene: PhotoScene, pose: Pose) -> np.ndarray:
    """Linear RGB with the carrier's shadow on the ground: a body rising from the bottom edge, a head on top,
    swaying with the walk. Canopy stays lit (the shadow falls on the ground in front)."""
    if scene.shadow_strength <= 0:
        return rgb
    height, width = mask.shape
    sway = 0.04 * math.sin(pose.x * 2.1)
    centre_x = width / 2 * (1 + scene.shadow_centre + sway)
    half_w, reach = scene.shadow_width * width, scene.shadow_reach * height
    shape = np.zeros((height, width), np.float32)
    cv2.ellipse(shape, (round(centre_x), height), (max(1, round(half_w)), max(1, round(reach))), 0, 0, 360, 1.0, -1)
    head = max(1, round(half_w * 0.45))
    cv2.circle(shape, (round(centre_x), round(height - reach - head * 0.6)), head, 1.0, -1)
    soft = cv2.GaussianBlur(shape, (0, 0), max(0.5, width / 160))
    shade = 1.0 - np.float32(scene.shadow_strength) * soft * ~mask
    return (rgb * shade[..., None]).astype(np.float32)
