"""The images and masks of one split of a built data set, as numpy arrays: what evaluation reads, without torch
(an ONNX model is evaluated where only the runtime is installed), and what the training Dataset builds on."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vinetrain.core.errors import VinetrainError
from vinetrain.core.io import read_mask, read_rgb
from vinetrain.core.metrics import as_target
from vinetrain.dataset.layout import Sample, ignore_path, read_manifest, select_split
from vinetrain.runtime.preprocess import to_unit_float


def as_network_pair(image: np.ndarray, mask: np.ndarray,
                    ignore: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(3 x H x W float32 image, 1 x H x W float32 target: 1 canopy, 0 background, IGNORED where `ignore`) from
    `load`'s H x W x 3 image and H x W mask."""
    return np.ascontiguousarray(image.transpose(2, 0, 1)), np.ascontiguousarray(as_target(mask, ignore))[None]


class SplitImages:
    """The samples of `split` (the manifest rows, so that results can be grouped by site and orientation)."""

    def __init__(self, root: str | Path, split: str) -> None:
        self.root = Path(root)
        self.split = split
        self.samples: list[Sample] = select_split(read_manifest(self.root), split)

    def __len__(self) -> int:
        return len(self.samples)

    def load(self, index: int) -> tuple[np.ndarray, np.ndarray]:
        """(H x W x 3 float32 image in [0, 1], H x W bool mask) of sample `index`."""
        sample = self.samples[index]
        image = to_unit_float(read_rgb(self.root / sample.image))
        mask = read_mask(self.root / sample.mask)
        if image.shape[:2] != mask.shape:
            raise VinetrainError(
                f"{self.root / sample.mask}: mask size {mask.shape} differs from its image {image.shape[:2]}"
            )
        return image, mask

    def load_ignore(self, index: int) -> np.ndarray | None:
        """The H x W bool mask of sample `index`'s pixels to leave out (layout.ignore_path), or None."""
        path = self.root / ignore_path(self.samples[index])
        return read_mask(path) if path.is_file() else None

    def batches(self, indices: list[int], size: int):
        """(indices, images N x 3 x H x W, masks N x 1 x H x W) in chunks of `size`, as `as_network_pair` gives."""
        for start in range(0, len(indices), size):
            chunk = indices[start : start + size]
            pairs = [as_network_pair(*self.load(i), self.load_ignore(i)) for i in chunk]
            yield chunk, np.stack([p[0] for p in pairs]), np.stack([p[1] for p in pairs])
