"""COCO object-detection JSON (`images`, `annotations`, `categories`) as regions per image.

A segmentation is a list of polygons ([x1, y1, x2, y2, ...], COCO's pixel coordinates: those of VIA), or a run-
length mask, uncompressed (`counts` a list) or compressed (`counts` a string; vinetrain.annotations.rle), with its
`size` [height, width]. An annotation without one is its `bbox` [x, y, width, height]. Each region carries the
attributes `category` (the category's name) and `category_id`, so `--label category=vine` (or `category_id=1`)
keeps the canopy's, and those of the annotation's `attributes` object (CVAT's COCO export writes one).
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Mapping
from typing import Any, TypeGuard

import numpy as np

from vinetrain.annotations.rle import coco_decode, coco_string_decode
from vinetrain.annotations.via import Bitmap, ImageAnnotation, Polygon, Region, Shape, ViaFile
from vinetrain.core.errors import VinetrainError


def is_coco(data: object) -> TypeGuard[dict[str, Any]]:
    return isinstance(data, dict) and {"images", "annotations", "categories"} <= data.keys()


def parse_coco(data: Mapping[str, Any], source: str) -> ViaFile:
    try:
        categories = {c["id"]: str(c.get("name", c["id"])) for c in data["categories"]}
        images = {image["id"]: str(image["file_name"]) for image in data["images"]}
        annotations = list(data["annotations"])
    except (KeyError, TypeError) as exc:
        raise VinetrainError(f"{source}: not a COCO file vinetrain reads (images need id and file_name, categories "
                             f"id and name; missing {exc})") from None
    regions: dict[object, list[Region]] = defaultdict(list)
    for number, annotation in enumerate(annotations):
        where = f"{source}: annotation {annotation.get('id', number) if isinstance(annotation, dict) else number}"
        if not isinstance(annotation, dict) or annotation.get("image_id") not in images:
            raise VinetrainError(f"{where}: no image_id of an image in the file")
        category = annotation.get("category_id")
        if category not in categories:
            raise VinetrainError(f"{where}: category_id {category!r} is none of the file's categories")
        filename = images[annotation["image_id"]]
        extra = found if isinstance(found := annotation.get("attributes"), dict) else {}
        attributes = {**extra, "category": categories[category], "category_id": str(category)}
        for index, shape in enumerate(_shapes(annotation, where)):
            regions[annotation["image_id"]].append(
                Region(shape, "polygon" if isinstance(shape, Polygon) else "mask", attributes, filename,
                       f"{annotation.get('id', number)}.{index}"))
    return ViaFile(source, "coco", tuple(ImageAnnotation(name, tuple(regions[key])) for key, name in images.items()))


def _shapes(annotation: Mapping[str, Any], where: str) -> list[Shape]:
    segmentation = annotation.get("segmentation")
    try:
        if isinstance(segmentation, list) and segmentation:
            polygons = [np.asarray(flat, dtype=np.float64).reshape(-1, 2) for flat in segmentation]
            if any(len(points) < 3 or not np.isfinite(points).all() for points in polygons):
                raise ValueError("a polygon needs 3 points or more")
            return [Polygon(points) for points in polygons]
        if isinstance(segmentation, dict):
            height, width = (int(v) for v in segmentation["size"])
            counts = segmentation["counts"]
            counts = coco_string_decode(counts) if isinstance(counts, str) else [int(c) for c in counts]
            return [Bitmap(coco_decode(counts, height, width))]
        x, y, w, h = (float(v) for v in annotation["bbox"])
        return [Polygon(np.array([[x, y], [x + w, y], [x + w, y + h], [x, y + h]]))]
    except VinetrainError as exc:
        raise VinetrainError(f"{where}: {exc}") from None
    except (KeyError, TypeError, ValueError) as exc:
        raise VinetrainError(f"{where}: unreadable segmentation ({exc})") from None
