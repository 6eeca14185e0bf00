"""Read VGG Image Annotator (VIA) files of every flavour into one list of regions per image.

The flavour is recognised from the JSON's structure, never from the file name:

- VIA 1 and VIA 2 "export annotations as JSON" files, and VIA 1 projects: a dict keyed by filename + file size,
  each value holding `filename` and `regions` (a dict keyed "0", "1", ... in VIA 1, a list in VIA 2);
- VIA 2 projects: `_via_settings`, `_via_img_metadata` (the dict above) and `_via_attributes`;
- VIA 3 projects: `project`, `config`, `attribute`, `file`, `view` and `metadata`, where a region's `xy` is
  [shape id, coordinates...] and its `av` maps attribute ids to option ids.

Every shape becomes one of four primitives (Polygon, Polyline, Ellipse, Point) in image pixel coordinates,
where (0, 0) is the top-left corner of the top-left pixel. Anything that cannot be read raises VinetrainError
naming the file, the image and the region.
"""

from __future__ import annotations

import math
import re
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath, PureWindowsPath
from typing import Any

import numpy as np

from vinetrain.core.errors import VinetrainError
from vinetrain.core.io import read_json


@dataclass(frozen=True, eq=False)
class Polygon:
    points: np.ndarray  # (N, 2) x, y; closed, N >= 3


@dataclass(frozen=True, eq=False)
class Polyline:
    points: np.ndarray  # (N, 2) x, y; open, N >= 2


@dataclass(frozen=True)
class Ellipse:
    cx: float
    cy: float
    rx: float
    ry: float
    theta: float = 0.0  # radians; rotates the x semi-axis towards +y (clockwise on screen), as VIA draws it


@dataclass(frozen=True)
class Point:
    x: float
    y: float


@dataclass(frozen=True, eq=False)
class Bitmap:
    """A mask drawn with a brush or stored as run lengths (COCO, CVAT, Supervisely, Label Studio, mask files):
    pixel (row r, column c) of `mask` is pixel (y + r, x + c) of the image."""
    mask: np.ndarray  # (h, w) bool
    x: int = 0
    y: int = 0


Shape = Polygon | Polyline | Ellipse | Point | Bitmap


@dataclass(frozen=True)
class Region:
    shape: Shape
    kind: str  # the shape's name in VIA terms ("rect", "circle", "extreme_circle", ...)
    attributes: Mapping[str, object] = field(default_factory=dict)
    filename: str = ""  # the image it belongs to
    id: str = ""  # its key in the VIA file: "0", "1", ... in VIA 1/2, a metadata id in VIA 3


@dataclass(frozen=True)
class ImageAnnotation:
    filename: str  # as written in the VIA file, relative to the images folder
    regions: tuple[Region, ...]


@dataclass(frozen=True)
class ViaFile:
    source: str  # the file the annotations came from, for messages
    flavour: str  # one of FLAVOURS
    images: tuple[ImageAnnotation, ...]


FLAVOURS = ("via1-json", "via2-json", "via2-project", "via3-project")
SHAPE_NAMES = ("polygon", "rect", "circle", "ellipse", "polyline", "point")
VIA3_SHAPES: dict[float, str] = {
    1: "point",
    2: "rect",
    3: "circle",
    4: "ellipse",
    5: "line",
    6: "polyline",
    7: "polygon",
    8: "extreme_rect",
    9: "extreme_circle",
}
_VIA3_CHECKBOX = 2
_VIA3_OPTION_TYPES = (2, 3, 4, 5)  # checkbox, radio, select, image: values are option ids


class _Bad(Exception):
    """A problem found deep inside one region; re-raised as VinetrainError with the file and region named."""


def read_via(path: str | Path) -> ViaFile:
    """Parse a VIA file of any supported flavour (see the module docstring)."""
    return parse_via(read_json(path), str(path))


def is_via(data: object) -> bool:
    """Whether decoded JSON has the structure of one of the VIA flavours (its regions unchecked; an empty object
    too, which parse_via refuses as listing no images)."""
    return isinstance(data, dict) and ("_via_img_metadata" in data or {"file", "view", "metadata"} <= data.keys()
                                       or all(_looks_like_image_entry(v) for v in data.values()))


def parse_via(data: object, source: str = "<VIA>") -> ViaFile:
    """Parse the decoded JSON of a VIA file; `source` names it in error messages."""
    if isinstance(data, dict) and "_via_img_metadata" in data:
        flavour, images = "via2-project", _parse_metadata_dict(data["_via_img_metadata"], source, project=True)
    elif isinstance(data, dict) and {"file", "view", "metadata"} <= data.keys():
        flavour, images = "via3-project", _parse_via3(data, source)
    elif isinstance(data, dict) and data and all(_looks_like_image_entry(v) for v in data.values()):
        images = _parse_metadata_dict(data, source, project=False)
        with_dict = any(isinstance(v.get("regions"), dict) for v in data.values())
        flavour = "via1-json" if with_dict else "via2-json"
    elif isinstance(data, dict) and not data:
        raise VinetrainError(f"{source}: the VIA file lists no images")
    else:
        raise VinetrainError(
            f"{source}: not a VIA file (expected a VIA 1/2 annotation export keyed by filename + size, "
            "a VIA 2 project with `_via_img_metadata`, or a VIA 3 project with `file`, `view` and `metadata`)"
        )
    if not images:
        raise VinetrainError(f"{source}: the VIA file lists no images")
    duplicates = sorted(name for name, n in Counter(image.filename for image in images).items() if n > 1)
    if duplicates:
        raise VinetrainError(f"{source}: image {duplicates[0]!r} is listed more than once; merge its entries in VIA")
    return ViaFile(source=source, flavour=flavour, images=tuple(images))


def _looks_like_image_entry(value: object) -> bool:
    return isinstance(value, dict) and "filename" in value and "regions" in value


# --- VIA 1 and 2 -------------------------------------------------------------------------------------------


def _parse_metadata_dict(metadata: object, source: str, project: bool) -> list[ImageAnnotation]:
    if not isinstance(metadata, dict):
        raise VinetrainError(f"{source}: `_via_img_metadata` must be a JSON object keyed by filename + size")
    images = []
    for key, entry in metadata.items():
        if not _looks_like_image_entry(entry):
            what = "`_via_img_metadata` entry" if project else "entry"
            raise VinetrainError(f"{source}: {what} {key!r} has no `filename` and `regions`; not a VIA image record")
        filename = entry["filename"]
        if not isinstance(filename, str) or not filename:
            raise VinetrainError(f"{source}: entry {key!r} has an empty or non-text `filename`")
        images.append(ImageAnnotation(filename, tuple(_parse_via2_regions(entry["regions"], filename, source))))
    return images


def _parse_via2_regions(regions: object, filename: str, source: str) -> Iterable[Region]:
    if isinstance(regions, dict):  # VIA 1: {"0": region, "1": region, ...}
        items = sorted(regions.items(), key=lambda kv: int(kv[0]) if kv[0].isdigit() else math.inf)
    elif isinstance(regions, list):
        items = [(str(i), region) for i, region in enumerate(regions)]
    else:
        raise VinetrainError(f"{source}: image {filename!r}: `regions` must be a list or an object")
    for index, region in items:
        try:
            if not isinstance(region, dict) or not isinstance(region.get("shape_attributes"), dict):
                raise _Bad("has no `shape_attributes` object")
            attributes = region.get("region_attributes", {})
            if not isinstance(attributes, dict):
                raise _Bad("`region_attributes` must be an object")
            kind, shape = _via2_shape(region["shape_attributes"])
        except _Bad as exc:
            raise VinetrainError(f"{source}: image {filename!r}, region {index}: {exc}") from None
        yield Region(shape, kind, attributes, filename, index)


def _via2_shape(attrs: Mapping[str, object]) -> tuple[str, Shape]:
    kind = attrs.get("name")
    if kind == "polygon":
        return kind, _polygon(_point_lists(attrs))
    if kind == "polyline":
        return kind, _polyline(_point_lists(attrs))
    if kind == "rect":
        return kind, _rect(*(_number(attrs, k) for k in ("x", "y", "width", "height")))
    if kind == "circle":
        r = _number(attrs, "r")
        return kind, _ellipse(_number(attrs, "cx"), _number(attrs, "cy"), r, r)
    if kind == "ellipse":
        theta = _number(attrs, "theta") if "theta" in attrs else 0.0
        cx, cy, rx, ry = (_number(attrs, key) for key in ("cx", "cy", "rx", "ry"))
        return kind, _ellipse(cx, cy, rx, ry, theta)
    if kind == "point":
        return kind, Point(_number(attrs, "cx"), _number(attrs, "cy"))
    raise _Bad(f"unknown shape {kind!r} (known shapes: {', '.join(SHAPE_NAMES)})")


def _point_lists(attrs: Mapping[str, object]) -> np.ndarray:
    xs, ys = attrs.get("all_points_x"), attrs.get("all_points_y")
    if not isinstance(xs, list) or not isinstance(ys, list):
        raise _Bad("needs lists `all_points_x` and `all_points_y`")
    if len(xs) != len(ys):
        raise _Bad(f"`all_points_x` has {len(xs)} values but `all_points_y` has {len(ys)}")
    return _points(xs + ys, len(xs), interleaved=False)


# --- VIA 3 -------------------------------------------------------------------------------------------------


def _parse_via3(data: Mapping[str, Any], source: str) -> list[ImageAnnotation]:
    files, views, metadata = data["file"], data["view"], data["metadata"]
    attributes = data.get("attribute", {})
    for name, part in (("file", files), ("view", views), ("metadata", metadata), ("attribute", attributes)):
        if not isinstance(part, dict):
            raise VinetrainError(f"{source}: VIA 3 `{name}` must be a JSON object")
    fnames: dict[str, str] = {}
    for fid, record in files.items():
        fname = record.get("fname") if isinstance(record, dict) else None
        if not isinstance(fname, str) or not fname:
            raise VinetrainError(f"{source}: VIA 3 file {fid!r} has no `fname`")
        fnames[str(fid)] = fname
    view_file: dict[str, str] = {}
    for vid, view in views.items():
        fids = view.get("fid_list") if isinstance(view, dict) else None
        if not isinstance(fids, list) or len(fids) != 1 or str(fids[0]) not in fnames:
            raise VinetrainError(f"{source}: VIA 3 view {vid!r} must show exactly one listed file (`fid_list`)")
        view_file[str(vid)] = fnames[str(fids[0])]
    regions: dict[str, list[Region]] = {name: [] for name in fnames.values()}
    for mid, meta in metadata.items():
        if not isinstance(meta, dict) or str(meta.get("vid")) not in view_file:
            raise VinetrainError(f"{source}: VIA 3 metadata {mid!r} refers to no listed view (`vid`)")
        filename = view_file[str(meta["vid"])]
        xy = meta.get("xy", [])
        if not xy:
            continue  # file-level or temporal metadata: no spatial region
        try:
            if meta.get("z"):
                raise _Bad("has a temporal coordinate `z` (a video region); only still images are supported")
            kind, shape = _via3_shape(xy)
            values = _via3_attributes(meta.get("av", {}), attributes)
        except _Bad as exc:
            raise VinetrainError(f"{source}: image {filename!r}, region {mid}: {exc}") from None
        regions[filename].append(Region(shape, kind, values, filename, str(mid)))
    return [ImageAnnotation(name, tuple(found)) for name, found in regions.items()]


def _via3_shape(xy: object) -> tuple[str, Shape]:
    if not isinstance(xy, list) or isinstance(xy[0], bool) or not isinstance(xy[0], int | float):
        raise _Bad(f"`xy` must be [shape id, coordinates...], got {xy!r}")
    kind = VIA3_SHAPES.get(xy[0])  # 7.0 finds 7, as JSON writers may emit whole floats
    if kind is None:
        known = ", ".join(f"{k} {v}" for k, v in VIA3_SHAPES.items())
        raise _Bad(f"unknown shape id {xy[0]} (known: {known})")
    coords = xy[1:]
    fixed = {"point": 2, "rect": 4, "circle": 3, "line": 4, "extreme_rect": 8, "extreme_circle": 6}
    if kind in fixed and len(coords) != fixed[kind]:
        raise _Bad(f"{kind} needs {fixed[kind]} coordinates in `xy`, got {len(coords)}")
    if kind == "ellipse" and len(coords) not in (4, 5):
        raise _Bad(f"ellipse needs cx, cy, rx, ry (and optionally theta) in `xy`, got {len(coords)} values")
    if kind in ("polygon", "polyline") and len(coords) % 2:
        raise _Bad(f"{kind} needs x, y pairs in `xy`, got an odd count ({len(coords)})")
    values = [_as_number(v, "xy") for v in coords]
    if kind == "point":
        return kind, Point(*values)
    if kind == "rect":
        return kind, _rect(*values)
    if kind in ("circle", "ellipse"):
        cx, cy, rx, *rest = values
        return kind, _ellipse(cx, cy, rx, rest[0] if kind == "ellipse" else rx, *rest[1:])
    points = _points(values, len(values) // 2, interleaved=True)
    if kind == "polygon":
        return kind, _polygon(points)
    if kind in ("line", "polyline"):
        return kind, _polyline(points)
    if kind == "extreme_rect":  # four extreme points (left, top, right, bottom in any order) bound the box
        (x0, y0), (x1, y1) = points.min(axis=0), points.max(axis=0)
        return kind, _rect(x0, y0, x1 - x0, y1 - y0)
    return kind, _circumcircle(points)


def _via3_attributes(av: object, attributes: Mapping[str, object]) -> dict[str, object]:
    """Attribute ids -> names, option ids -> option names; checkbox values become {option: True} as in VIA 2."""
    if not isinstance(av, dict):
        raise _Bad("`av` must be an object of attribute id -> value")
    values: dict[str, object] = {}
    for aid, value in av.items():
        spec = attributes.get(str(aid))
        if not isinstance(spec, dict):
            values[str(aid)] = value
            continue
        options = found if isinstance(found := spec.get("options"), dict) else {}
        name = str(spec.get("aname", aid))
        if spec.get("type") == _VIA3_CHECKBOX:
            ids = value.keys() if isinstance(value, dict) else str(value).split(",")
            values[name] = {str(options.get(i.strip(), i.strip())): True for i in ids if i.strip()}
        elif spec.get("type") in _VIA3_OPTION_TYPES and isinstance(value, str):
            values[name] = options.get(value, value)
        else:
            values[name] = value
    return values


# --- geometry and validation -------------------------------------------------------------------------------


def _as_number(value: object, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise _Bad(f"`{key}` must hold finite numbers, got {value!r}")
    return float(value)


def _number(attrs: Mapping[str, object], key: str) -> float:
    if key not in attrs:
        raise _Bad(f"{attrs.get('name')} has no `{key}`")
    return _as_number(attrs[key], key)


def _points(values: Sequence[object], count: int, interleaved: bool) -> np.ndarray:
    numbers = np.array([_as_number(v, "points") for v in values], dtype=np.float64)
    if interleaved:
        return numbers.reshape(count, 2)
    return np.stack([numbers[:count], numbers[count:]], axis=1)


def _polygon(points: np.ndarray) -> Polygon:
    # VIA 1 repeats the first vertex at the end; a closing duplicate is not a vertex of its own.
    if len(points) > 1 and np.array_equal(points[0], points[-1]):
        points = points[:-1]
    if len(points) < 3:
        raise _Bad(f"polygon has {len(points)} distinct point(s); at least 3 are needed")
    return Polygon(points)


def _polyline(points: np.ndarray) -> Polyline:
    if len(points) < 2:
        raise _Bad(f"polyline has {len(points)} point(s); at least 2 are needed")
    return Polyline(points)


def _rect(x: float, y: float, width: float, height: float) -> Polygon:
    if width <= 0 or height <= 0:
        raise _Bad(f"rect has width {width:g} and height {height:g}; both must be positive")
    return Polygon(np.array([[x, y], [x + width, y], [x + width, y + height], [x, y + height]], dtype=np.float64))


def _ellipse(cx: float, cy: float, rx: float, ry: float, theta: float = 0.0) -> Ellipse:
    if rx <= 0 or ry <= 0:
        raise _Bad(f"radius {min(rx, ry):g} must be positive")
    return Ellipse(cx, cy, rx, ry, theta)


def _circumcircle(points: np.ndarray) -> Ellipse:
    """The circle through three points on its circumference (VIA 3's extreme circle)."""
    (ax, ay), (bx, by), (cx, cy) = points
    d = 2.0 * (ax * (by - cy) + bx * (cy - ay) + cx * (ay - by))
    if abs(d) < 1e-9:
        raise _Bad("extreme circle's three points are collinear; they define no circle")
    a2, b2, c2 = ax * ax + ay * ay, bx * bx + by * by, cx * cx + cy * cy
    ux = (a2 * (by - cy) + b2 * (cy - ay) + c2 * (ay - by)) / d
    uy = (a2 * (cx - bx) + b2 * (ax - cx) + c2 * (bx - ax)) / d
    r = math.hypot(ax - ux, ay - uy)
    return _ellipse(ux, uy, r, r)


# --- file names ---------------------------------------------------------------------------------------------


_URL = re.compile(r"^[a-zA-Z][a-zA-Z0-9+.-]*://")


def resolve_image(images: Path, filename: str, source: str) -> Path:
    """`filename` (possibly with sub-folders) inside `images`; names that would leave it are refused."""
    if _URL.match(filename):
        raise VinetrainError(f"{source}: image {filename!r} is a URL; download the images and pass --images")
    windows = PureWindowsPath(filename)
    posix = PurePosixPath(filename.replace("\\", "/"))
    if posix.is_absolute() or windows.drive or windows.root:
        raise VinetrainError(f"{source}: image {filename!r} is an absolute path; names must be relative to --images")
    if ".." in posix.parts:
        raise VinetrainError(f"{source}: image {filename!r} leaves the --images folder ('..' is not allowed)")
    return images.joinpath(*posix.parts)
