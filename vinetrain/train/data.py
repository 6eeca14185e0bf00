"""The training and validation splits of a data set, checked before any time is spent training."""

from __future__ import annotations

from pathlib import Path

from vinetrain.core.errors import VinetrainError
from vinetrain.core.io import read_mask
from vinetrain.dataset.segmentation import SegmentationDataset


def check_split(dataset: SegmentationDataset, what: str) -> tuple[int, int]:
    """Refuse an empty split, one with missing files or one without any canopy; return the (height, width) of
    its first sample.

    A split without canopy gives nothing to learn (or every validation IoU undefined, vinetrain.core.metrics), and
    training on it would only end in a network that predicts nothing. Every mask may be read to tell, which the
    small data sets of this task (hundreds of small PNGs) allow; the search stops at the first with canopy.
    """
    if len(dataset) == 0:
        raise VinetrainError(f"{dataset.root}: the {dataset.split!r} split is empty ({what})")
    for sample in dataset.samples:
        for name in (sample.image, sample.mask):
            if not (dataset.root / name).is_file():
                raise VinetrainError(f"{dataset.root}: manifest lists {name} ({sample.id}) but the file is missing")
    image, _ = dataset.load(0)  # also checks that its mask has the image's size
    if not any(read_mask(dataset.root / sample.mask).any() for sample in dataset.samples):
        raise VinetrainError(f"{dataset.root}: no mask of the {dataset.split!r} split has canopy "
                             f"({len(dataset)} mask(s)): were the masks exported empty?")
    return image.shape[0], image.shape[1]


def training_splits(root: str | Path, augment: bool,
                    seed: int) -> tuple[SegmentationDataset, SegmentationDataset, tuple[int, int]]:
    train = SegmentationDataset(root, "train", augment=augment, seed=seed)
    val = SegmentationDataset(root, "val")
    size = check_split(train, "nothing to train on")
    val_size = check_split(val, "early stopping needs validation images; rebuild with a validation share")
    if val_size != size:
        raise VinetrainError(f"{root}: validation images are {val_size[1]}x{val_size[0]} but training images "
                             f"are {size[1]}x{size[0]}; rebuild the data set")
    return train, val, size
