"""What the camera does to the rendered light and depth: exposure, blur, noise, gamma; and at the `field`
level the faults of a RealSense D435i on a moving robot.

Field depth follows the stereo sensor: noise with std c * z^2 (disparity noise turned into depth), no data
where the other imager cannot see the point (a band left of every near object), at some depth edges and on
structures thinner than the matching window (wires, shoot tips) or mirror-like (puddles). Field colour has
auto-exposure metered on the frame, glare when the camera faces a low sun, rolling shutter and motion blur
from the robot's motion, and the JPEG of a robot's log.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from vinetrain.world import field as fld
from vinetrain.world.camera import Motion

GAMMA_LEVELS = 4096
_GAMMA_TABLE = np.rint((np.arange(GAMMA_LEVELS) / (GAMMA_LEVELS - 1)) ** (1.0 / 2.2) * 255.0).astype(np.uint8)
BASELINE_M = 0.05  # between the D435i's infrared imagers
EDGE_JUMP = 0.08  # a depth step of this share of the depth is an edge where stereo matching may fail
EDGE_DROP = 0.25  # share of edge pixels lost
FRAGILE_DROP = 0.85  # share of wire, shoot-tip and puddle pixels lost
METER_TARGET = 0.22  # mean linear luminance auto-exposure steers to
METER_STRENGTH = 0.5  # < 1: the AE loop corrects only part of a brightness change
READOUT_S = 0.02  # rolling shutter: top to bottom row
EXPOSURE_S = 0.008  # at the site's nominal exposure; longer when auto-exposure opens up
JPEG_QUALITY = 80


def gamma(image: np.ndarray) -> np.ndarray:
    # Display gamma through a 4096-entry table: a power function per pixel costs more than the whole shading.
    levels = np.clip(image * np.float32(GAMMA_LEVELS - 1) + np.float32(0.5), 0, GAMMA_LEVELS - 1).astype(np.int32)
    return _GAMMA_TABLE[levels]


def clean_image(rgb: np.ndarray, world, rng: np.random.Generator | None) -> np.ndarray:
    look = world.appearance
    image = rgb * np.float32(look.exposure)
    if rng is not None:
        blur = look.motion_blur_px * rgb.shape[1] / 640.0 * rng.uniform(0.3, 1.0)
        if blur >= 1.0:
            length = int(round(blur)) * 2 + 1
            image = cv2.blur(image, (length, 1))
        image = image + np.float32(look.noise_sigma) * rng.standard_normal(image.shape, dtype=np.float32)
    return gamma(image)


def field_image(rgb: np.ndarray, world, pose, k: np.ndarray, motion: Motion | None,
                rng: np.random.Generator | None) -> np.ndarray:
    look, scene = world.appearance, world.field
    height, width = rgb.shape[:2]
    image = rgb + _glare(world, pose, k, width, height)
    a, _ = world.layout.to_rows(pose.x, pose.y)
    luminance = float(np.mean(image[::4, ::4] @ np.array([0.2126, 0.7152, 0.0722], np.float32)))
    metered = float(np.clip((METER_TARGET / max(luminance, 1e-3)) ** METER_STRENGTH, 0.5, 2.0))
    gain = look.exposure * metered * fld.exposure_drift(scene, float(a))
    image = image * np.float32(gain)
    if motion is not None:
        image = _rolling_shutter(image, motion, k)
        # Blur: image motion during the exposure, which lengthens as auto-exposure opens up in dim frames.
        exposure_s = EXPOSURE_S * metered
        flow_x = (abs(motion.yaw_rate) + motion.speed / 2.0) * k[0, 0] * exposure_s
        flow_y = abs(motion.pitch_rate) * k[1, 1] * exposure_s
        if flow_x >= 1.0:
            image = cv2.blur(image, (int(round(flow_x)) | 1, 1))
        if flow_y >= 1.0:
            image = cv2.blur(image, (1, int(round(flow_y)) | 1))
    if rng is not None:
        # Shot noise grows with the signal; the read-noise floor is the site's noise_sigma.
        sigma = np.float32(look.noise_sigma) * (0.6 + 0.8 * np.sqrt(np.clip(image, 0.0, 1.0)))
        image = image + sigma * rng.standard_normal(image.shape, dtype=np.float32)
    encoded = cv2.imencode(".jpg", gamma(image)[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])[1]
    decoded = cv2.imdecode(encoded, cv2.IMREAD_COLOR)
    assert decoded is not None  # the JPEG encoded just above
    return np.ascontiguousarray(decoded[..., ::-1])


def _glare(world, pose, k: np.ndarray, width: int, height: int) -> np.ndarray | float:
    """Veiling glare of a sun near the field of view: a warm haze, strongest on the sun's side of the frame."""
    look, scene = world.appearance, world.field
    if scene.overcast:
        return 0.0
    a, _ = world.layout.to_rows(pose.x, pose.y)
    elevation = math.radians(look.sun_elevation_deg)
    relative = math.radians(look.sun_azimuth_deg) + float(world.layout.heading(a)) - pose.yaw
    facing = math.cos(relative) * math.cos(elevation)
    strength = 0.5 * max(0.0, (facing - 0.4) / 0.6) ** 2
    if strength <= 0.0:
        return 0.0
    # Where the sun would be in the image (it may be outside): the glare falls off from there.
    sun_x = k[0, 2] - k[0, 0] * math.tan(max(min(relative, 1.4), -1.4))
    sun_y = k[1, 2] - k[1, 1] * math.tan(min(elevation, 1.4))
    xs = (np.arange(width, dtype=np.float32) - sun_x) / width
    ys = (np.arange(height, dtype=np.float32) - sun_y) / width
    falloff = 1.0 / (1.0 + 4.0 * (xs[None, :] ** 2 + ys[:, None] ** 2))
    return (strength * falloff)[..., None] * np.array([1.0, 0.95, 0.85], np.float32)


def _rolling_shutter(image: np.ndarray, motion: Motion, k: np.ndarray) -> np.ndarray:
    """Rows are read one after another: turning shears the frame sideways, pitching stretches it vertically."""
    height = image.shape[0]
    shear = motion.yaw_rate * READOUT_S * k[0, 0] / height  # pixels of shift per row
    stretch = motion.pitch_rate * READOUT_S * k[1, 1] / height
    if abs(shear) * height < 0.25 and abs(stretch) * height < 0.25:
        return image
    centre = height / 2.0
    warp = np.array([[1.0, shear, -shear * centre], [0.0, 1.0 + stretch, -stretch * centre]], np.float32)
    return cv2.warpAffine(image, warp, (image.shape[1], height), flags=cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_REPLICATE)


def field_depth(z: np.ndarray, fragile: np.ndarray, world, k: np.ndarray,
                rng: np.random.Generator | None) -> np.ndarray:
    """RealSense-like depth from exact z-depth (0 = no data): noise, occlusion band, edge and thin-object holes.

    Without `rng` only the holes that need no chance are made: the stereo shadow and every fragile pixel.
    """
    valid = z > 0
    disparity = np.where(valid, k[0, 0] * BASELINE_M / np.where(valid, z, 1.0), 0.0).astype(np.float32)
    # A point is hidden from the second imager when something s pixels to its right is nearer by more than
    # s pixels of disparity: the stereo shadow left of every near object.
    occluded = np.zeros_like(valid)
    reach = int(min(math.ceil(float(disparity.max(initial=0.0))), z.shape[1] - 1))
    for s in range(1, reach + 1):
        occluded[:, :-s] |= disparity[:, s:] - disparity[:, :-s] >= s
    out = np.where(occluded, 0.0, z).astype(np.float32)
    if rng is None:
        return np.where(fragile, 0.0, out).astype(np.float32)
    jump = np.zeros_like(valid)
    step_x = np.abs(np.diff(z, axis=1)) > EDGE_JUMP * np.maximum(z[:, 1:], z[:, :-1])
    step_y = np.abs(np.diff(z, axis=0)) > EDGE_JUMP * np.maximum(z[1:], z[:-1])
    jump[:, 1:] |= step_x
    jump[:, :-1] |= step_x
    jump[1:] |= step_y
    jump[:-1] |= step_y
    # Matching works on small windows, so lost pixels and noise come in 2 x 2 blocks; the noise's std is c * z^2.
    chance = _blocks(rng.random(_block_shape(z), dtype=np.float32), z.shape)
    lost = (jump & (chance < EDGE_DROP)) | (fragile & (chance < FRAGILE_DROP))
    noise = _blocks(rng.standard_normal(_block_shape(z), dtype=np.float32), z.shape)
    noisy = out + np.float32(world.field.depth_noise) * out * out * noise
    noisy = np.where(lost | (noisy <= 0) | (noisy > world.camera.max_range), 0.0, noisy)
    return noisy.astype(np.float32)


def _block_shape(image: np.ndarray) -> tuple[int, int]:
    return (image.shape[0] + 1) // 2, (image.shape[1] + 1) // 2


def _blocks(values: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    return np.repeat(np.repeat(values, 2, axis=0), 2, axis=1)[: shape[0], : shape[1]]
