"""LabelMe JSON (one file per image: `shapes`, `imagePath`, `imageHeight`, `imageWidth`), a folder of them.

shape_type: polygon, rectangle (two corners), circle (centre and a point on it), line and linestrip
(polylines), point, and mask (two corners of a box and `mask`, a base64 PNG of the box). The image is the
file `imagePath` names, taken by its name alone (LabelMe stores it relative to the JSON, e.g. ../images/x.jpg).
Each region carries the attribute `label`.
"""

from __future__ import annotations

import base64
import binascii
from collections.abc import Mapping
from pathlib import Path, PurePosixPath
from typing import Any, TypeGuard

import cv2
import numpy as np

from vinetrain.annotations.via import Bitmap, Ellipse, ImageAnnotation, Point, Polygon, Polyline, Region, Shape, ViaFile
from vinetrain.core.errors import VinetrainError
from vinetrain.core.io import read_json


def is_labelme(data: object) -> TypeGuard[dict[str, Any]]:
    return isinstance(data, dict) and "shapes" in data and "imagePath" in data


def labelme_files(folder: Path) -> list[Path]:
    return sorted(path for path in folder.glob("*.json") if is_labelme(_quiet_json(path)))


def _quiet_json(path: Path) -> object:
    try:
        return read_json(path)
    except VinetrainError:
        return None


def read_labelme(path: Path) -> ViaFile:
    """One LabelMe file, or every LabelMe file of a folder."""
    files = labelme_files(path) if path.is_dir() else [path]
    if not files:
        raise VinetrainError(f"{path}: no LabelMe JSON files (with shapes and imagePath) in this folder")
    return ViaFile(str(path), "labelme", tuple(parse_labelme(read_json(file), str(file)) for file in files))


def parse_labelme(data: object, source: str) -> ImageAnnotation:
    if not is_labelme(data) or not isinstance(data["shapes"], list):
        raise VinetrainError(f"{source}: not a LabelMe file (needs shapes, a list, and imagePath)")
    filename = PurePosixPath(str(data["imagePath"]).replace("\\", "/")).name
    regions = []
    for index, shape in enumerate(data["shapes"]):
        where = f"{source}: shape {index + 1}"
        if not isinstance(shape, dict):
            raise VinetrainError(f"{where}: not an object")
        kind = str(shape.get("shape_type") or "polygon")
        regions.append(Region(_shape(shape, kind, where), kind, {"label": str(shape.get("label", ""))}, filename,
                              str(index)))
    return ImageAnnotation(filename, tuple(regions))


def _shape(shape: Mapping[str, Any], kind: str, where: str) -> Shape:
    try:
        points = np.asarray(shape.get("points"), dtype=np.float64).reshape(-1, 2)
    except (TypeError, ValueError):
        raise VinetrainError(f"{where}: points must be [x, y] pairs") from None
    least = {"polygon": 3, "rectangle": 2, "circle": 2, "line": 2, "linestrip": 2, "point": 1, "mask": 2}
    if kind not in least:
        raise VinetrainError(f"{where}: shape_type {kind!r} is none of {', '.join(least)}")
    if len(points) < least[kind] or not np.isfinite(points).all():
        raise VinetrainError(f"{where}: a {kind} needs {least[kind]} or more points")
    if kind == "polygon":
        return Polygon(points)
    if kind in ("line", "linestrip"):
        return Polyline(points)
    if kind == "point":
        return Point(*points[0])
    if kind == "circle":
        (cx, cy), edge = points[0], points[1]
        radius = float(np.hypot(*(edge - points[0])))
        return Ellipse(float(cx), float(cy), radius, radius)
    (x0, y0), (x1, y1) = points.min(axis=0), points.max(axis=0)
    if kind == "rectangle":
        return Polygon(np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]))
    try:
        png = base64.b64decode(str(shape.get("mask", "")), validate=True)
    except (binascii.Error, ValueError):
        raise VinetrainError(f"{where}: mask is not base64") from None
    decoded = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_GRAYSCALE) if png else None
    if decoded is None:
        raise VinetrainError(f"{where}: mask is not a PNG image")
    return Bitmap(decoded > 0, int(round(x0)), int(round(y0)))
