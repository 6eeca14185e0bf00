"""A Supervisely project folder: meta.json (the classes) and DATASET/ann/<image name>.json per image.

An annotation's `objects` are polygons (`points.exterior`, less its `points.interior` holes), rectangles (two
corners), points, polylines (`line`) and bitmaps (`bitmap.data`: base64 of a zlib-compressed PNG whose alpha, or
single channel, is the mask; `bitmap.origin`: its top-left pixel [x, y]). The image is named after its annotation
file (frame.jpg.json: frame.jpg), in --images (the dataset's img/ folder). Each region carries the attribute
`class`, the object's classTitle.
"""

from __future__ import annotations

import base64
import binascii
import zlib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from vinetrain.annotations.raster import polygon_with_holes
from vinetrain.annotations.via import Bitmap, ImageAnnotation, Point, Polygon, Polyline, Region, Shape, ViaFile
from vinetrain.core.errors import VinetrainError
from vinetrain.core.io import read_json


def is_supervisely(folder: Path) -> bool:
    return (folder / "meta.json").is_file() and any(folder.glob("*/ann/*.json"))


def read_supervisely(folder: Path) -> ViaFile:
    meta = read_json(folder / "meta.json")
    if not isinstance(meta, dict) or not isinstance(meta.get("classes"), list):
        raise VinetrainError(f"{folder / 'meta.json'}: not a Supervisely meta.json (no list of classes)")
    files = sorted(folder.glob("*/ann/*.json"))
    if not files:
        raise VinetrainError(f"{folder}: a Supervisely project without DATASET/ann/*.json annotation files")
    return ViaFile(str(folder), "supervisely", tuple(_image(read_json(path), path) for path in files))


def _image(data: object, path: Path) -> ImageAnnotation:
    filename = path.name.removesuffix(".json")
    if not isinstance(data, dict) or not isinstance(data.get("objects"), list):
        raise VinetrainError(f"{path}: not a Supervisely annotation (no list of objects)")
    regions = []
    for index, item in enumerate(data["objects"]):
        where = f"{path}: object {index + 1}"
        if not isinstance(item, dict):
            raise VinetrainError(f"{where}: not an object")
        kind = str(item.get("geometryType", ""))
        regions.append(Region(_shape(item, kind, where), kind, {"class": str(item.get("classTitle", ""))}, filename,
                              str(item.get("id", index))))
    return ImageAnnotation(filename, tuple(regions))


def _points(values: object, where: str, least: int) -> np.ndarray:
    try:
        points = np.asarray(values, dtype=np.float64).reshape(-1, 2)
    except (TypeError, ValueError):
        raise VinetrainError(f"{where}: points must be [x, y] pairs") from None
    if len(points) < least or not np.isfinite(points).all():
        raise VinetrainError(f"{where}: {least} or more points needed")
    return points


def _shape(item: Mapping[str, Any], kind: str, where: str) -> Shape:
    points = found if isinstance(found := item.get("points"), dict) else {}
    if kind == "polygon":
        exterior = _points(points.get("exterior"), where, 3)
        holes = [_points(hole, where, 3) for hole in points.get("interior") or []]
        return polygon_with_holes(exterior, holes) if holes else Polygon(exterior)
    if kind == "rectangle":
        (x0, y0), (x1, y1) = _points(points.get("exterior"), where, 2)[:2]
        return Polygon(np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]))
    if kind == "line":
        return Polyline(_points(points.get("exterior"), where, 2))
    if kind == "point":
        return Point(*_points(points.get("exterior"), where, 1)[0])
    if kind == "bitmap":
        bitmap = found if isinstance(found := item.get("bitmap"), dict) else {}
        try:
            png = zlib.decompress(base64.b64decode(str(bitmap.get("data", "")), validate=True))
            x, y = (int(v) for v in bitmap["origin"])
        except (binascii.Error, zlib.error, KeyError, TypeError, ValueError):
            raise VinetrainError(f"{where}: bitmap.data must be base64 of a zlib-compressed PNG, with an origin "
                                 "[x, y]") from None
        image = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED)
        if image is None:
            raise VinetrainError(f"{where}: bitmap.data holds no PNG image")
        channels = image.reshape(*image.shape[:2], -1)
        mask = channels[..., 3] if channels.shape[2] == 4 else channels.max(axis=2)
        return Bitmap(mask > 0, x, y)
    raise VinetrainError(f"{where}: geometryType {kind!r} is none of polygon, rectangle, line, point, bitmap")
