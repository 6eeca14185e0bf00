"""A PyTorch Dataset over a built data set, with optional training augmentations."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from vinetrain.dataset.layout import Sample, read_manifest, select_split
from vinetrain.errors import VinetrainError
from vinetrain.io import read_mask, read_rgb


def augment(image: np.ndarray, mask: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Photometric jitter and horizontal flips: vineyards differ in light and colour, and rows are symmetric.

    `image` is float32 HxWx3 in [0, 1]; geometry changes apply to the mask as well.
    """
    if rng.random() < 0.5:
        image, mask = image[:, ::-1], mask[:, ::-1]
    gain = rng.uniform(0.7, 1.3)
    offset = rng.uniform(-0.08, 0.08)
    channel_gain = rng.uniform(0.9, 1.1, size=3).astype(np.float32)
    image = image * (gain * channel_gain) + offset
    mean = image.mean(axis=2, keepdims=True)
    saturation = rng.uniform(0.7, 1.3)
    image = mean + (image - mean) * saturation
    return np.clip(image, 0.0, 1.0).astype(np.float32), mask


class SegmentationDataset(Dataset):
    """(image, mask) pairs of one split: image float32 3xHxW in [0, 1], mask float32 1xHxW in {0, 1}.

    `samples` (the manifest rows) stay available so that evaluation can group results by site and orientation.
    Augmentation randomness is a pure function of (seed, epoch, index), so it is the same in every DataLoader
    worker and after a resume.
    """

    def __init__(self, root: str | Path, split: str, augment: bool = False, seed: int = 0) -> None:
        self.root = Path(root)
        self.split = split
        self.samples: list[Sample] = select_split(read_manifest(self.root), split)
        self.augment = augment
        self.seed = seed
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        """Augmentations depend on (seed, epoch, index) only, so a resumed run sees the same images."""
        self.epoch = epoch

    def __len__(self) -> int:
        return len(self.samples)

    def load(self, index: int) -> tuple[np.ndarray, np.ndarray]:
        sample = self.samples[index]
        image = read_rgb(self.root / sample.image).astype(np.float32) / 255.0
        mask = read_mask(self.root / sample.mask)
        if image.shape[:2] != mask.shape:
            raise VinetrainError(
                f"{self.root / sample.mask}: mask size {mask.shape} differs from its image {image.shape[:2]}"
            )
        return image, mask

    def __getitem__(self, index: int) -> tuple[torch.Tensor, torch.Tensor]:
        image, mask = self.load(index)
        if self.augment:
            image, mask = augment(image, mask, np.random.default_rng((self.seed, self.epoch, index)))
        image_t = torch.from_numpy(np.ascontiguousarray(image.transpose(2, 0, 1)))
        mask_t = torch.from_numpy(np.ascontiguousarray(mask, dtype=np.float32))[None]
        return image_t, mask_t
