"""What `control` and `control-eval` read besides the model: folders of frames, given masks, and the depth frame
of each colour frame, paired by name under one rule for both commands.

A depth frame pairs with the colour frame of the same stem (`frame_0001.jpg` with `depth/frame_0001.png`), never by
position: the depth of another drive, or one missing file, would otherwise shift every pair and the depth cut would
cut the wrong canopy without a word.
"""

from __future__ import annotations

import warnings
from collections import Counter
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from vinetrain.core.errors import VinetrainError, VinetrainWarning
from vinetrain.core.io import is_grayscale, list_images, read_mask

SHOWN = 3  # names quoted in an error about unmatched frames
SMALLEST_FRAME = 32  # pixels a side: less than any camera gives


def listed(folder: Path, flag: str, what: str) -> list[Path]:
    """The image files of the folder given as `flag`, in name order; refused when it is no folder or holds none."""
    if folder.is_file():
        raise VinetrainError(f"{flag} {folder}: a file, not a folder of {what}")
    if not folder.is_dir():
        raise VinetrainError(f"{flag} {folder}: not found")
    files = list_images(folder)
    if not files:
        raise VinetrainError(f"{flag} {folder}: no image files in this folder of {what}")
    return files


def paired_depth(frames: Sequence[Path], depth: Path, flag: str) -> list[Path]:
    """The depth file of each colour frame: the one of the same stem in `depth`."""
    files = listed(depth, flag, "depth frames")
    by_stem = {path.stem: path for path in files}
    if len(by_stem) != len(files):
        twice = sorted(stem for stem, count in Counter(p.stem for p in files).items() if count > 1)
        raise VinetrainError(f"{flag} {depth}: several depth frames named {', '.join(twice[:SHOWN])} (stems "
                             "must be unique: a depth frame pairs with the colour frame of its name)")
    missing = [frame.name for frame in frames if frame.stem not in by_stem]
    if missing:
        raise VinetrainError(f"{flag} {depth}: no depth frame of the same name for {len(missing)} of "
                             f"{len(frames)} colour frames (first: {', '.join(missing[:SHOWN])}); depth frames pair "
                             "with colour frames by name, e.g. frame_0001.jpg with frame_0001.png")
    return [by_stem[frame.stem] for frame in frames]


def check_camera_frame(name: str, rgb: np.ndarray) -> None:
    """Warn of a first frame no camera gives, which would get commands as any other does, without a word."""
    height, width = rgb.shape[:2]
    if min(height, width) < SMALLEST_FRAME:
        warnings.warn(f"{name}: a {width}x{height} frame, smaller than any camera's ({SMALLEST_FRAME} pixels a side "
                      "at least): the network sees it blown up to its input size, and its commands mean little",
                      VinetrainWarning, stacklevel=2)
    if is_grayscale(rgb):
        warnings.warn(f"{name}: a grayscale frame (its three channels are equal), while the network tells canopy "
                      "by colour: give the colour stream", VinetrainWarning, stacklevel=2)


def warn_no_depth(missing: str) -> None:
    """The one warning of both commands when a sequence has no depth: `missing` says what was not there."""
    warnings.warn(f"{missing}: the depth cut is skipped, so canopy of far rows counts as obstacle",
                  VinetrainWarning, stacklevel=3)


def read_single_channel_mask(path: Path) -> np.ndarray:
    """A mask file as bool (True = canopy, core.io.mask_values' rule), refused unless it has one channel: a
    photo given as --masks would make canopy of whatever is bright, and the controller would steer by it."""
    return read_mask(path, single_channel=True)
