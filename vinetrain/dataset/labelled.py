"""A labelled folder: images and their masks (and, for some, pixels to leave out) in folders of their own, paired
by file stem, as labelling tools and published data sets hand them over; what `evaluate --images --masks` scores
without building a data set.

    IMAGES/<stem>.<any image format>    the frames, each at its own size
    MASKS/<stem>.<png, ...>             canopy masks of the same size (0/255, 0/1, or label indices with 255 void)
    IGNORE/<stem>.png                   optional, for the frames that need it: 255 = a pixel left out
"""

from __future__ import annotations

import warnings
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vinetrain.core.errors import VinetrainError, VinetrainWarning
from vinetrain.core.io import list_images, read_mask, read_mask_and_ignore, read_rgb

SHOWN = 5  # names quoted in a message about unpaired files


def _by_stem(folder: Path, flag: str) -> dict[str, Path]:
    if not folder.is_dir():
        raise VinetrainError(f"{flag} {folder}: {'a file, not a folder' if folder.exists() else 'folder not found'}")
    files = list_images(folder)
    twice = sorted(stem for stem, count in Counter(p.stem for p in files).items() if count > 1)
    if twice:
        raise VinetrainError(f"{flag} {folder}: several files named {', '.join(twice[:SHOWN])} (e.g. a .jpg and a "
                             ".png); files pair by name, so stems must be unique")
    return {path.stem: path for path in files}


def _listing(names: list[str]) -> str:
    more = f" and {len(names) - SHOWN} more" if len(names) > SHOWN else ""
    return ", ".join(names[:SHOWN]) + more


@dataclass(frozen=True)
class LabelledFolder:
    images: list[Path]
    masks: list[Path]
    ignores: list[Path | None]

    @property
    def ids(self) -> list[str]:
        return [path.stem for path in self.images]

    def __len__(self) -> int:
        return len(self.images)

    def load(self, index: int) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """(H x W x 3 uint8 RGB, H x W bool canopy, H x W bool pixels to leave out or None) of pair `index`: the
        ignore file's pixels and a label-index mask's 255 alike."""
        rgb = read_rgb(self.images[index])
        mask, ignore = read_mask_and_ignore(self.masks[index])
        path = self.ignores[index]
        if path is not None:
            given = read_mask(path)
            if given.shape != mask.shape:
                raise VinetrainError(f"{path}: {given.shape[1]}x{given.shape[0]}, but its mask "
                                     f"{self.masks[index].name} is {mask.shape[1]}x{mask.shape[0]}")
            ignore = given if ignore is None else ignore | given
        if mask.shape != rgb.shape[:2]:
            raise VinetrainError(f"{self.masks[index]}: mask is {mask.shape[1]}x{mask.shape[0]} but its image "
                                 f"{self.images[index].name} is {rgb.shape[1]}x{rgb.shape[0]}")
        return rgb, mask, ignore


def pair_folders(images: str | Path, masks: str | Path, ignore: str | Path | None = None,
                 skip_unpaired: bool = False) -> LabelledFolder:
    """The pairs of `images` and `masks` by stem, with the file of `ignore` of the same stem where there is one.

    An image without a mask, a mask without an image, or an ignore file without a pair is listed and refused
    (a renamed or missing file would otherwise change the figures without a word), unless `skip_unpaired`, where
    they are left out with a warning.
    """
    by_image = _by_stem(Path(images), "--images")
    by_mask = _by_stem(Path(masks), "--masks")
    by_ignore = _by_stem(Path(ignore), "--ignore") if ignore is not None else {}
    paired = sorted(set(by_image) & set(by_mask))
    problems = [(f"{len(stems)} image(s) without a mask in {masks}", stems)
                for stems in [sorted(set(by_image) - set(by_mask))] if stems]
    problems += [(f"{len(stems)} mask(s) without an image in {images}", stems)
                 for stems in [sorted(set(by_mask) - set(by_image))] if stems]
    problems += [(f"{len(stems)} ignore file(s) without an image and a mask", stems)
                 for stems in [sorted(set(by_ignore) - set(paired))] if stems]
    if problems:
        told = "; ".join(f"{what}: {_listing(stems)}" for what, stems in problems)
        if not skip_unpaired or not paired:
            hint = "pass --skip-unpaired to score the pairs alone" if paired else "no image has its mask"
            raise VinetrainError(f"{told} ({hint}; images and masks pair by file name without its suffix)")
        warnings.warn(f"left out, unpaired: {told}", VinetrainWarning, stacklevel=2)
    if not paired:
        raise VinetrainError(f"--images {images}: no images to score")
    return LabelledFolder([by_image[s] for s in paired], [by_mask[s] for s in paired],
                          [by_ignore.get(s) for s in paired])
