"""A wide-angle lens: barrel distortion and vignetting on top of the pinhole render.

The distortion is the one-parameter radial model on normalised image coordinates,

    x_pinhole = x_image * (1 + k * r_image^2),  r_image^2 = x_image^2 + y_image^2,

so k > 0 pulls the scene's borders in (barrel): straight rows and posts bow outwards, as in footage from the
action cameras and wide RGB-D lenses that vineyard robots carry. Every output pixel is one pinhole ray, so the
renderer casts a pinhole image wide enough for the corners' rays and the lens only remaps it: z-depth and the
true mask move with the colours and stay exact (nearest neighbour for both).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from vinetrain.world.camera import Camera


def pinhole_extent(camera: Camera) -> tuple[float, float]:
    """tan of the half field of view, horizontally and vertically, that the pinhole render must cover."""
    x, y = math.tan(math.radians(camera.hfov_deg) / 2), math.tan(math.radians(camera.vfov_deg) / 2)
    stretch = 1.0 + camera.distortion * (x * x + y * y)  # the corner ray is the widest
    return x * stretch, y * stretch


def pinhole_render(camera: Camera, width: int, height: int) -> tuple[np.ndarray, int, int]:
    """Intrinsics and size of the pinhole image to render for an output of `width` x `height`.

    As many pixels per radian at the centre as the output has would cost (1 + k r^2)^2 times the pixels; the
    geometric mean of the centre's and the corners' density keeps the border sharp where the lens compresses it,
    at about the square root of that cost.
    """
    x, y = math.tan(math.radians(camera.hfov_deg) / 2), math.tan(math.radians(camera.vfov_deg) / 2)
    wide_x, wide_y = pinhole_extent(camera)
    scale = math.sqrt(wide_x / x)
    render_w, render_h = max(8, round(width * wide_x / x / scale)), max(8, round(height * wide_y / y / scale))
    fx, fy = render_w / 2 / wide_x, render_h / 2 / wide_y
    return np.array([[fx, 0.0, render_w / 2], [0.0, fy, render_h / 2], [0.0, 0.0, 1.0]]), render_w, render_h


def lens_maps(camera: Camera, k_out: np.ndarray, k_render: np.ndarray, width: int,
              height: int) -> tuple[np.ndarray, np.ndarray]:
    """cv2.remap maps: for each output pixel, where its ray falls in the pinhole render."""
    x = (np.arange(width, dtype=np.float32) + 0.5 - k_out[0, 2]) / k_out[0, 0]
    y = (np.arange(height, dtype=np.float32) + 0.5 - k_out[1, 2]) / k_out[1, 1]
    xx, yy = np.meshgrid(x, y)
    stretch = 1.0 + np.float32(camera.distortion) * (xx * xx + yy * yy)
    map_x = (xx * stretch * k_render[0, 0] + k_render[0, 2] - 0.5).astype(np.float32)
    map_y = (yy * stretch * k_render[1, 1] + k_render[1, 2] - 0.5).astype(np.float32)
    return map_x, map_y


def through_lens(image: np.ndarray, maps: tuple[np.ndarray, np.ndarray], nearest: bool) -> np.ndarray:
    interpolation = cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR
    source = image.astype(np.uint8) if image.dtype == bool else image
    out = cv2.remap(np.ascontiguousarray(source), maps[0], maps[1], interpolation, borderMode=cv2.BORDER_REPLICATE)
    return out.astype(bool) if image.dtype == bool else out


def vignette(rgb: np.ndarray, strength: float) -> np.ndarray:
    """Linear RGB darkened towards the corners: 1 - strength at the corners, a cos^4-like fall-off."""
    height, width = rgb.shape[:2]
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float32)
    r2 = ((xx + 0.5) / width * 2 - 1) ** 2 / 2 + ((yy + 0.5) / height * 2 - 1) ** 2 / 2
    return (rgb * (1.0 - np.float32(strength) * r2 ** 1.5)[..., None]).astype(np.float32)
