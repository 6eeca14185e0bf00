"""CVAT for images 1.1 XML (<annotations> with one <image name width height> per frame) as regions per image.

Shapes: <polygon points="x,y;x,y;...">, <polyline>, <box xtl ytl xbr ybr>, <ellipse cx cy rx ry rotation>,
<points> and <mask rle left top width height> (vinetrain.annotations.rle). Each region carries the attribute
`label` and its own <attribute name="...">value</attribute> children, so `--label label=vine` keeps the canopy's.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from vinetrain.annotations.rle import cvat_decode
from vinetrain.annotations.via import Bitmap, Ellipse, ImageAnnotation, Point, Polygon, Polyline, Region, Shape, ViaFile
from vinetrain.core.errors import VinetrainError

SHAPES = ("polygon", "polyline", "box", "ellipse", "points", "mask")


def parse_cvat_root(root: ET.Element, source: str) -> ViaFile:
    images = []
    for number, image in enumerate(root.iter("image")):
        name = image.get("name")
        if not name:
            raise VinetrainError(f"{source}: <image> number {number + 1} has no name")
        regions = []
        for index, element in enumerate(child for child in image if child.tag in SHAPES):
            where = f"{source}: image {name!r}, <{element.tag}> number {index + 1}"
            attributes = {"label": element.get("label", "")}
            attributes |= {a.get("name", ""): (a.text or "") for a in element.findall("attribute")}
            for shape in _shapes(element, where):
                regions.append(Region(shape, element.tag, attributes, name, str(index)))
        images.append(ImageAnnotation(name, tuple(regions)))
    if not images:
        raise VinetrainError(f"{source}: a CVAT file without any <image>; export the task as 'CVAT for images 1.1'")
    return ViaFile(source, "cvat", tuple(images))


def read_cvat(path: Path) -> ViaFile:
    root = parse_xml(path)
    if root.tag != "annotations":
        raise VinetrainError(f"{path}: an XML file whose root is <{root.tag}>, not CVAT's <annotations>")
    return parse_cvat_root(root, str(path))


def parse_xml(path: Path) -> ET.Element:
    try:
        return ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise VinetrainError(f"{path}: not well-formed XML ({exc})") from None


def _number(element: ET.Element, key: str, where: str) -> float:
    try:
        value = float(element.get(key, "nan"))
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise VinetrainError(f"{where}: attribute {key} missing or not a number")
    return value


def _points(element: ET.Element, where: str, least: int) -> np.ndarray:
    try:
        points = np.array([[float(v) for v in pair.split(",")] for pair in element.get("points", "").split(";")])
    except ValueError:
        points = np.zeros((0, 2))
    if points.ndim != 2 or points.shape[1] != 2 or len(points) < least or not np.isfinite(points).all():
        raise VinetrainError(f"{where}: points must be {least} or more 'x,y' pairs separated by ';'")
    return points


def _shapes(element: ET.Element, where: str) -> list[Shape]:
    tag = element.tag
    if tag == "polygon":
        return [Polygon(_points(element, where, 3))]
    if tag == "polyline":
        return [Polyline(_points(element, where, 2))]
    if tag == "points":
        return [Point(float(x), float(y)) for x, y in _points(element, where, 1)]
    if tag == "box":
        x0, y0, x1, y1 = (_number(element, key, where) for key in ("xtl", "ytl", "xbr", "ybr"))
        return [Polygon(np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]))]
    if tag == "ellipse":
        cx, cy, rx, ry = (_number(element, key, where) for key in ("cx", "cy", "rx", "ry"))
        return [Ellipse(cx, cy, rx, ry, math.radians(float(element.get("rotation", "0") or 0)))]
    left, top, width, height = (int(_number(element, key, where)) for key in ("left", "top", "width", "height"))
    try:
        counts = [int(v) for v in element.get("rle", "").split(",")]
    except ValueError:
        raise VinetrainError(f"{where}: rle must be comma-separated whole numbers") from None
    try:
        return [Bitmap(cvat_decode(counts, width, height), left, top)]
    except VinetrainError as exc:
        raise VinetrainError(f"{where}: {exc}") from None
