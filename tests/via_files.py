"""VIA files of every flavour, built from one flavour-neutral description, for tests.

A shape is a tuple: ("polygon", xs, ys), ("polyline", xs, ys), ("rect", x, y, w, h), ("circle", cx, cy, r),
("ellipse", cx, cy, rx, ry, theta), ("point", x, y). `images` maps a file name to a list of (shape, attributes).
The layouts follow what the VIA applications save (VIA 1.0.x, 2.0.x and 3.0.x).
"""

from __future__ import annotations

import math

VIA3_IDS = {"point": 1, "rect": 2, "circle": 3, "ellipse": 4, "polyline": 6, "polygon": 7}


def shape_attributes(shape: tuple) -> dict:
    kind, *values = shape
    if kind in ("polygon", "polyline"):
        xs, ys = values
        return {"name": kind, "all_points_x": list(xs), "all_points_y": list(ys)}
    if kind == "rect":
        return dict(zip(("name", "x", "y", "width", "height"), (kind, *values), strict=True))
    if kind == "circle":
        return dict(zip(("name", "cx", "cy", "r"), (kind, *values), strict=True))
    if kind == "ellipse":
        return dict(zip(("name", "cx", "cy", "rx", "ry", "theta"), (kind, *values), strict=True))
    if kind == "point":
        return dict(zip(("name", "cx", "cy"), (kind, *values), strict=True))
    raise ValueError(kind)


def via1_json(images: dict[str, list]) -> dict:
    """VIA 1 "export annotations as JSON" (also a VIA 1 project): regions keyed "0", "1", ..."""
    return {
        f"{name}{1000 + i}": {
            "fileref": "",
            "size": 1000 + i,
            "filename": name,
            "base64_img_data": "",
            "file_attributes": {},
            "regions": {
                str(j): {"shape_attributes": shape_attributes(shape), "region_attributes": dict(attrs)}
                for j, (shape, attrs) in enumerate(regions)
            },
        }
        for i, (name, regions) in enumerate(images.items())
    }


def via2_json(images: dict[str, list]) -> dict:
    """VIA 2 "export annotations as JSON": regions as a list."""
    return {
        f"{name}{1000 + i}": {
            "filename": name,
            "size": 1000 + i,
            "regions": [
                {"shape_attributes": shape_attributes(shape), "region_attributes": dict(attrs)}
                for shape, attrs in regions
            ],
            "file_attributes": {},
        }
        for i, (name, regions) in enumerate(images.items())
    }


def via2_project(images: dict[str, list]) -> dict:
    return {
        "_via_settings": {"ui": {}, "core": {"buffer_size": 18, "filepath": {}, "default_filepath": ""},
                          "project": {"name": "test"}},
        "_via_img_metadata": via2_json(images),
        "_via_attributes": {"region": {}, "file": {}},
        "_via_data_format_version": "2.0.10",
        "_via_image_id_list": list(via2_json(images)),
    }


def via3_xy(shape: tuple) -> list:
    kind, *values = shape
    if kind in ("polygon", "polyline"):
        xs, ys = values
        return [VIA3_IDS[kind], *(v for pair in zip(xs, ys, strict=True) for v in pair)]
    if kind == "ellipse":
        *axes, theta = values
        return [VIA3_IDS[kind], *axes, theta] if theta else [VIA3_IDS[kind], *axes]
    return [VIA3_IDS[kind], *values]


def via3_project(images: dict[str, list], xy_of=via3_xy) -> dict:
    """VIA 3 project; every region attribute becomes a text attribute (type 1) named after its key."""
    keys = sorted({key for regions in images.values() for _, attrs in regions for key in attrs})
    attribute_ids = {key: str(i + 1) for i, key in enumerate(keys)}
    files, views, metadata = {}, {}, {}
    for i, (name, regions) in enumerate(images.items(), start=1):
        files[str(i)] = {"fid": str(i), "fname": name, "type": 2, "loc": 1, "src": ""}
        views[str(i)] = {"fid_list": [str(i)]}
        for j, (shape, attrs) in enumerate(regions):
            metadata[f"{i}_r{j}"] = {
                "vid": str(i),
                "flg": 0,
                "z": [],
                "xy": xy_of(shape),
                "av": {attribute_ids[k]: v for k, v in attrs.items()},
            }
    return {
        "project": {"pid": "__VIA_PROJECT_ID__", "rev": "__VIA_PROJECT_REV_ID__", "pname": "test",
                    "creator": "VGG Image Annotator", "created": 0, "vid_list": list(views)},
        "config": {"file": {"loc_prefix": {"1": "", "2": "", "3": "", "4": ""}}, "ui": {}},
        "attribute": {
            aid: {"aname": key, "anchor_id": "FILE1_Z0_XY1", "type": 1, "desc": "", "options": {},
                  "default_option_id": ""}
            for key, aid in attribute_ids.items()
        },
        "file": files,
        "view": views,
        "metadata": metadata,
    }


FLAVOURS = {"via1-json": via1_json, "via2-json": via2_json, "via2-project": via2_project, "via3-project": via3_project}


def area(shape: tuple, line_width: float = 10.0) -> float:
    """The shape's area computed by hand (shoelace, w * h, pi r^2, pi rx ry, stroke with round caps)."""
    kind, *values = shape
    if kind == "polygon":
        xs, ys = values
        n = len(xs)
        return abs(sum(xs[i] * ys[(i + 1) % n] - xs[(i + 1) % n] * ys[i] for i in range(n))) / 2
    if kind == "rect":
        return values[2] * values[3]
    if kind == "circle":
        return math.pi * values[2] ** 2
    if kind == "ellipse":
        return math.pi * values[2] * values[3]
    if kind == "polyline":  # straight segments meeting at no angle below 90 degrees in the tests' lines
        xs, ys = values
        length = sum(math.hypot(xs[i + 1] - xs[i], ys[i + 1] - ys[i]) for i in range(len(xs) - 1))
        return length * line_width + math.pi * (line_width / 2) ** 2
    return 0.0
