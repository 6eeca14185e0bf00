"""A pinhole camera on a ground robot, modelled on the RealSense D435i colour stream."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vinetrain.core import paper
from vinetrain.core.errors import VinetrainError


@dataclass(frozen=True)
class Pose:
    """Robot pose on the ground: position (m) and heading (rad, counter-clockwise from +x).

    `pitch` and `roll` (rad) are the extra camera rotation that bumpy terrain adds on top of the camera tilt.
    """

    x: float
    y: float
    yaw: float
    pitch: float = 0.0
    roll: float = 0.0


@dataclass(frozen=True)
class Motion:
    """How the camera moves while a frame is exposed: forward speed (m/s) and yaw and pitch rates (rad/s).

    Only the `field` realism level uses it, for rolling shutter and motion blur.
    """

    speed: float = 0.0
    yaw_rate: float = 0.0
    pitch_rate: float = 0.0


@dataclass(frozen=True)
class Camera:
    """Field of view in degrees, height above the ground (m) and downward tilt (deg), and its lens.

    The field of view is kept whatever the image size, as when a 16:9 frame is resized to 224 x 224 for the
    network, so pixels are not square unless the size has the field of view's aspect ratio. A pinhole by default;
    `distortion` > 0 is the barrel distortion of a wide-angle lens (vinetrain.world.lens: the field of view is
    then the one at the image centre's scale, and the lens sees more towards the borders) and `vignetting` the
    share of light lost in the image corners.
    """

    hfov_deg: float = paper.CAMERA_HFOV_DEG
    vfov_deg: float = paper.CAMERA_VFOV_DEG
    height: float = paper.CAMERA_HEIGHT_M
    tilt_deg: float = paper.CAMERA_TILT_DEG
    max_range: float = paper.DEPTH_MAX_RANGE_M
    distortion: float = 0.0
    vignetting: float = 0.0

    def __post_init__(self) -> None:
        if not (1.0 < self.hfov_deg < 170.0 and 1.0 < self.vfov_deg < 170.0):
            raise VinetrainError(f"field of view {self.hfov_deg} x {self.vfov_deg} deg is out of range (1-170)")
        if self.height <= 0:
            raise VinetrainError(f"camera height must be positive, got {self.height}")
        if not (0.0 <= self.distortion <= 1.0 and 0.0 <= self.vignetting < 1.0):
            raise VinetrainError(f"lens distortion {self.distortion} (0-1) or vignetting {self.vignetting} (0-1) "
                                 "is out of range")

    def intrinsics(self, width: int, height: int) -> np.ndarray:
        fx = (width / 2.0) / math.tan(math.radians(self.hfov_deg) / 2.0)
        fy = (height / 2.0) / math.tan(math.radians(self.vfov_deg) / 2.0)
        return np.array([[fx, 0.0, width / 2.0], [0.0, fy, height / 2.0], [0.0, 0.0, 1.0]])


def rotation_to_level(pitch: float, roll: float) -> np.ndarray:
    """Rotation taking rays in the camera frame (x right, y down, z forward) to the frame of a level camera.

    `pitch` > 0 looks down; `roll` > 0 turns the image clockwise as seen by the viewer.
    """
    cp, sp, cr, sr = math.cos(pitch), math.sin(pitch), math.cos(roll), math.sin(roll)
    pitch_matrix = np.array([[1.0, 0.0, 0.0], [0.0, cp, sp], [0.0, -sp, cp]])
    roll_matrix = np.array([[cr, -sr, 0.0], [sr, cr, 0.0], [0.0, 0.0, 1.0]])
    return pitch_matrix @ roll_matrix
