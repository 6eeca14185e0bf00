"""A folder of binary masks, one per image and named after it (frame_0001.png for frame_0001.jpg), as regions:
each mask is one region covering its image, read by the one mask rule (0/255, 0/1, label indices), with the
attribute `source` = mask."""

from __future__ import annotations

from pathlib import Path

from vinetrain.annotations.via import Bitmap, ImageAnnotation, Region, ViaFile
from vinetrain.core.errors import VinetrainError
from vinetrain.core.io import list_images, read_mask


def read_mask_folder(folder: Path, images: Path) -> ViaFile:
    masks = list_images(folder)
    if not masks:
        raise VinetrainError(f"{folder}: no mask images in this folder")
    frames = {path.stem: path.name for path in list_images(images)} if images.is_dir() else {}
    annotated = []
    for path in masks:
        filename = frames.get(path.stem, path.name)  # a mask without an image is named so by annotate-refine
        annotated.append(ImageAnnotation(filename, (Region(Bitmap(read_mask(path)), "mask", {"source": "mask"},
                                                           filename, path.stem),)))
    return ViaFile(str(folder), "masks", tuple(annotated))
