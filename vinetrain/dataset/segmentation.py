"""A PyTorch Dataset over a built data set, with the training augmentations."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import torch
from torch.utils.data import Dataset

from vinetrain.dataset.split import SplitImages, as_network_pair


def augment(image: np.ndarray, mask: np.ndarray, rng: np.random.Generator,
            ignore: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Flips, a small zoom and roll, and photometric changes as wide as those between vineyards: (image, mask,
    ignore).

    `image` is float32 HxWx3 in [0, 1]; geometry changes apply to the mask and the pixels to leave out (`ignore`, if
    any) as well (nearest neighbour, so they stay binary). The photometric ranges follow what differs from site to
    site (vinetrain.world.appearance draws foliage, grass and soil colours within +-25-30% per channel, exposure,
    haze, sensor noise and motion blur): a network that saw only its own site's colours loses canopy on a site whose
    leaves are yellower or darker, and takes for canopy grass as green as its leaves (scripts/site_pairs.py measures
    both).
    """
    if rng.random() < 0.5:
        image, mask = image[:, ::-1], mask[:, ::-1]
        ignore = None if ignore is None else ignore[:, ::-1]
    image, mask, ignore = _zoom_and_roll(image, mask, rng, ignore)
    if rng.random() < 0.5:
        image = _recolour_background(image, mask, rng)
    image = _shift_hue(image, rng.uniform(-12.0, 12.0))
    gain = rng.uniform(0.65, 1.35) * rng.uniform(0.8, 1.2, size=3)
    image = image * gain.astype(np.float32) + np.float32(rng.uniform(-0.08, 0.08))
    mean = image.mean(axis=2, keepdims=True)
    image = mean + (image - mean) * np.float32(rng.uniform(0.6, 1.4))
    image = np.clip(image, 0.0, 1.0) ** np.float32(rng.uniform(0.75, 1.35))
    if rng.random() < 0.3:
        image = image + (np.float32(rng.uniform(0.6, 0.9)) - image) * np.float32(rng.uniform(0.05, 0.3))  # haze
    if rng.random() < 0.3:
        image = _lower_resolution(image, rng.uniform(0.45, 0.8))
    if rng.random() < 0.4:
        image = cv2.GaussianBlur(image, (0, 0), rng.uniform(0.4, 1.6))
    if rng.random() < 0.5:
        image = image + rng.normal(0.0, rng.uniform(0.005, 0.03), image.shape).astype(np.float32)
    image = np.clip(image, 0.0, 1.0).astype(np.float32)
    if rng.random() < 0.3:
        image = _jpeg(image, int(rng.integers(30, 90)))
    return image, mask, ignore


def _lower_resolution(image: np.ndarray, scale: float) -> np.ndarray:
    """Down and up again: footage from phones and action cameras is often compressed video of a few hundred
    pixels, softer than any render, and real frames (the paper's data set among them) come at that resolution."""
    height, width = image.shape[:2]
    small = cv2.resize(image, (max(8, round(width * scale)), max(8, round(height * scale))),
                       interpolation=cv2.INTER_AREA)
    return cv2.resize(small, (width, height), interpolation=cv2.INTER_LINEAR)


def _jpeg(image: np.ndarray, quality: int) -> np.ndarray:
    """The blocks and ringing of a compressed frame, which renders never have."""
    encoded = cv2.imencode(".jpg", (image * 255).round().astype(np.uint8), [cv2.IMWRITE_JPEG_QUALITY, quality])[1]
    decoded = cv2.imdecode(encoded, cv2.IMREAD_UNCHANGED)
    assert decoded is not None  # the JPEG encoded just above
    return decoded.astype(np.float32) / np.float32(255)


def _zoom_and_roll(image: np.ndarray, mask: np.ndarray, rng: np.random.Generator,
                   ignore: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Up to 20% closer and +-6 degrees of camera roll about a point near the centre: rows seen from another
    distance and a rover on uneven ground. Zooming in only, so no border has to be invented."""
    height, width = mask.shape
    scale = rng.uniform(1.0, 1.2)
    angle = rng.uniform(-6.0, 6.0)
    centre = (width / 2 * rng.uniform(0.9, 1.1), height / 2 * rng.uniform(0.9, 1.1))
    # Rolling needs a little zoom of its own to keep the corners inside the frame.
    scale *= 1.0 + abs(np.sin(np.radians(angle))) * (width + height) / min(width, height) / 2
    matrix = cv2.getRotationMatrix2D(centre, angle, scale)
    image = cv2.warpAffine(np.ascontiguousarray(image), matrix, (width, height), flags=cv2.INTER_LINEAR,
                           borderMode=cv2.BORDER_REFLECT)

    def warp_nearest(binary: np.ndarray) -> np.ndarray:
        return cv2.warpAffine(np.ascontiguousarray(binary.astype(np.uint8)), matrix, (width, height),
                              flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_REFLECT) > 0

    return image, warp_nearest(mask), None if ignore is None else warp_nearest(ignore)


def _recolour_background(image: np.ndarray, mask: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Soil, grass and sky in other hues, green ones included, often more saturated and lighter, while the canopy
    may pale: grass greener and brighter than hazy leaves must stay background (on one measured site, `est`, the
    grass was both, the reverse of every training site). Blended through a blurred mask, so no artificial edge
    marks the canopy's outline."""
    alpha = cv2.GaussianBlur(mask.astype(np.float32), (0, 0), 1.5)[..., None]
    hsv = cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2HSV)
    background, canopy = hsv.copy(), hsv
    background[..., 0] = (background[..., 0] + rng.uniform(-60.0, 60.0)) % 360.0
    background[..., 1] = np.clip(background[..., 1] * rng.uniform(0.8, 1.6), 0.0, 1.0)
    background[..., 2] = np.clip(background[..., 2] * rng.uniform(0.85, 1.3), 0.0, 1.0)
    canopy[..., 1] = np.clip(canopy[..., 1] * rng.uniform(0.6, 1.1), 0.0, 1.0)
    return alpha * cv2.cvtColor(canopy, cv2.COLOR_HSV2RGB) + (1.0 - alpha) * cv2.cvtColor(background, cv2.COLOR_HSV2RGB)


def _shift_hue(image: np.ndarray, degrees: float) -> np.ndarray:
    hsv = cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2HSV)  # float input: hue in degrees
    hsv[..., 0] = (hsv[..., 0] + degrees) % 360.0
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)


class SegmentationDataset(SplitImages, Dataset):
    """(image, mask) pairs of one split as tensors for training: image float32 3xHxW in [0, 1], mask float32
    1xHxW in {0, 1} (core.metrics.IGNORED on the pixels the data set leaves out), with optional augmentation.

    Augmentation randomness is a pure function of (seed, epoch, index), so it is the same in every DataLoader
    worker and after a resume.
    """

    def __init__(self, root: str | Path, split: str, augment: bool = False, seed: int = 0) -> None:
        super().__init__(root, split)
        self.augment = augment
        self.seed = seed
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        """Augmentations depend on (seed, epoch, index) only, so a resumed run sees the same images."""
        self.epoch = epoch

    def __getitem__(self, index: int) -> tuple[torch.Tensor, torch.Tensor]:
        image, mask = self.load(index)
        ignore = self.load_ignore(index)
        if self.augment:
            image, mask, ignore = augment(image, mask, np.random.default_rng((self.seed, self.epoch, index)), ignore)
        network_image, target = as_network_pair(image, mask, ignore)
        return torch.from_numpy(network_image), torch.from_numpy(target)
