"""VIA parsing: every flavour, every shape, the class filter, file names, and clear errors."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from via_files import FLAVOURS, area, via2_json, via3_project

from vinetrain.annotations import write
from vinetrain.annotations.labels import parse_label_filter, region_matches
from vinetrain.annotations.raster import rasterise
from vinetrain.annotations.via import (
    Ellipse,
    Point,
    Polygon,
    Polyline,
    parse_via,
    read_via,
    resolve_image,
)
from vinetrain.core.errors import VinetrainError

BALLOON = Path(__file__).resolve().parents[2] / "shared" / "via-samples" / "balloon_via1_export.json"

SHAPES = [
    ("polygon", [20, 120, 70], [20, 30, 110]),
    ("rect", 130, 20, 60, 40),
    ("circle", 60, 160, 30),
    ("ellipse", 160, 150, 35, 20, 0.6),
    ("polyline", [20, 180], [220, 220]),
    ("point", 10, 240),
]


def rasterised_area(shape, flavour):
    parsed = parse_via(FLAVOURS[flavour]({"a.jpg": [(shape, {})]}))
    assert parsed.flavour == flavour
    return rasterise(parsed.images[0].regions, 250, 260, line_width=10).sum()


@pytest.mark.parametrize("flavour", sorted(FLAVOURS))
@pytest.mark.parametrize("shape", SHAPES, ids=[s[0] for s in SHAPES])
def test_every_shape_in_every_flavour_rasterises_to_its_hand_computed_area(flavour, shape):
    expected = area(shape)  # shoelace 4500, 60 * 40, pi 30^2, pi 35 * 20, 160 * 10 + pi 5^2, 0 (a point)
    assert rasterised_area(shape, flavour) == pytest.approx(expected, rel=0.02, abs=0)


def test_flavours_are_recognised_from_structure():
    images = {"a.jpg": [(SHAPES[0], {})]}
    assert {name: parse_via(make(images)).flavour for name, make in FLAVOURS.items()} == {
        name: name for name in FLAVOURS
    }


def test_via1_region_keys_are_read_in_numeric_order():
    data = FLAVOURS["via1-json"]({"a.jpg": [(("circle", 5, 5, i + 1), {}) for i in range(12)]})
    entry = next(iter(data.values()))
    entry["regions"] = dict(reversed(list(entry["regions"].items())))  # "11", "10", ..., "0"
    regions = parse_via(data).images[0].regions
    assert [r.id for r in regions] == [str(i) for i in range(12)]
    assert [r.shape.rx for r in regions] == list(range(1, 13))


def test_via1_closing_vertex_is_not_counted_as_a_point():
    data = via2_json({"a.jpg": [(("polygon", [0, 10, 0, 0], [0, 0, 10, 0]), {})]})
    (region,) = parse_via(data).images[0].regions
    assert len(region.shape.points) == 3


def test_synth_writer_round_trips_through_the_parser():
    polygons = [np.array([[10, 10], [60, 12], [40, 50]]), np.array([[70, 5], [90, 5], [90, 30], [70, 30]])]
    data = write.via2_project([write.AnnotatedImage("f_0001.jpg", 1234, polygons)])
    parsed = parse_via(json.loads(json.dumps(data)))
    assert parsed.flavour == "via2-project"
    (image,) = parsed.images
    assert image.filename == "f_0001.jpg"
    assert [r.attributes for r in image.regions] == [{"type": "vine"}] * 2
    for region, polygon in zip(image.regions, polygons, strict=True):
        np.testing.assert_array_equal(region.shape.points, polygon)
    assert rasterise(image.regions, 100, 60).sum() == pytest.approx(0.5 * abs(50 * 40 - 2 * 30) + 20 * 25, abs=40)


coordinate = st.integers(0, 400)
shapes = st.one_of(
    st.tuples(st.just("polygon"), st.lists(coordinate, min_size=3, max_size=6), st.lists(coordinate, min_size=3,
              max_size=6)).filter(lambda s: len(s[1]) == len(s[2]) and len(set(zip(s[1], s[2], strict=True))) >= 3
                                  and s[1][0] != s[1][-1]),
    st.tuples(st.just("rect"), coordinate, coordinate, st.integers(1, 100), st.integers(1, 100)),
    st.tuples(st.just("circle"), coordinate, coordinate, st.integers(1, 100)),
    st.tuples(st.just("ellipse"), coordinate, coordinate, st.integers(1, 80), st.integers(1, 80),
              st.floats(-3.0, 3.0)),
    st.tuples(st.just("point"), coordinate, coordinate),
)
label = st.sampled_from(["vine", "grass", "post"])


@given(st.sampled_from(sorted(FLAVOURS)), st.lists(st.tuples(shapes, label), min_size=1, max_size=5))
@settings(max_examples=80, deadline=None)
def test_parsed_geometry_and_attributes_equal_what_was_written(flavour, regions):
    data = FLAVOURS[flavour]({"sub/a b.jpg": [(shape, {"type": kind}) for shape, kind in regions]})
    (image,) = parse_via(json.loads(json.dumps(data))).images
    assert image.filename == "sub/a b.jpg"
    assert len(image.regions) == len(regions)
    for parsed, (shape, kind) in zip(image.regions, regions, strict=True):
        assert parsed.attributes == {"type": kind}
        name, *values = shape
        if name == "polygon":
            np.testing.assert_array_equal(parsed.shape.points, np.c_[values[0], values[1]])
        elif name == "rect":
            x, y, w, h = values
            np.testing.assert_array_equal(parsed.shape.points, [[x, y], [x + w, y], [x + w, y + h], [x, y + h]])
        elif name == "circle":
            assert parsed.shape == Ellipse(*values[:2], values[2], values[2])
        elif name == "ellipse":
            assert parsed.shape == Ellipse(*values)
        else:
            assert parsed.shape == Point(*values)


def test_via3_reads_all_nine_shape_ids():
    metadata = {
        "point": [1, 5, 6],
        "rect": [2, 10, 20, 30, 40],
        "circle": [3, 50, 60, 7],
        "ellipse": [4, 50, 60, 7, 3],
        "line": [5, 0, 0, 10, 0],
        "polyline": [6, 0, 0, 10, 0, 10, 10],
        "polygon": [7, 0, 0, 10, 0, 10, 10],
        "extreme_rect": [8, 10, 25, 20, 20, 40, 30, 25, 60],  # left, top, right, bottom points
        "extreme_circle": [9, 130, 100, 100, 130, 70, 100],  # three points of the circle (100, 100), r = 30
    }
    data = via3_project({"a.jpg": [(("point", 0, 0), {})]})
    data["metadata"] = {kind: {"vid": "1", "flg": 0, "z": [], "xy": xy, "av": {}} for kind, xy in metadata.items()}
    regions = {r.id: r for r in parse_via(data).images[0].regions}
    assert {r.kind for r in regions.values()} == set(metadata)
    assert regions["point"].shape == Point(5, 6)
    assert regions["circle"].shape == Ellipse(50, 60, 7, 7)
    assert regions["ellipse"].shape == Ellipse(50, 60, 7, 3)
    assert isinstance(regions["line"].shape, Polyline) and isinstance(regions["polygon"].shape, Polygon)
    np.testing.assert_array_equal(regions["extreme_rect"].shape.points, [[10, 20], [40, 20], [40, 60], [10, 60]])
    circle = regions["extreme_circle"].shape
    assert (circle.cx, circle.cy, circle.rx, circle.ry) == pytest.approx((100, 100, 30, 30))
    assert rasterise([regions["extreme_circle"]], 200, 200).sum() == pytest.approx(math.pi * 900, rel=0.02)
    assert rasterise([regions["extreme_rect"]], 200, 200).sum() == 30 * 40
    line = rasterise([regions["line"]], 200, 200, line_width=4).sum()
    assert line == pytest.approx(10 * 2 + math.pi * 2**2 / 4, rel=0.05)  # y >= 0 of a 4-wide stroke along y = 0


def test_via3_option_ids_become_option_names():
    data = via3_project({"a.jpg": [(("rect", 0, 0, 5, 5), {}), (("rect", 0, 0, 5, 5), {})]})
    data["attribute"] = {
        "1": {"aname": "type", "type": 3, "options": {"0": "vine", "1": "grass"}, "default_option_id": ""},
        "2": {"aname": "tags", "type": 2, "options": {"0": "vine", "1": "dry", "2": "sunlit"}},
    }
    data["metadata"]["1_r0"]["av"] = {"1": "0", "2": "1,2"}
    data["metadata"]["1_r1"]["av"] = {"1": "1"}
    first, second = parse_via(data).images[0].regions
    assert first.attributes == {"type": "vine", "tags": {"dry": True, "sunlit": True}}
    assert second.attributes == {"type": "grass"}
    assert region_matches(first, parse_label_filter(["type=vine"]))
    assert not region_matches(second, parse_label_filter(["type=vine"]))
    assert region_matches(first, parse_label_filter(["tags=sunlit"]))


def test_class_filter_on_strings_checkboxes_and_missing_keys():
    data = via2_json({"a.jpg": [
        (("rect", 0, 0, 5, 5), {"type": "vine"}),
        (("rect", 0, 0, 5, 5), {"type": {"vine": True, "grass": False}}),
        (("rect", 0, 0, 5, 5), {"type": {"vine": False, "grass": True}}),
        (("rect", 0, 0, 5, 5), {"other": "vine"}),
        (("rect", 0, 0, 5, 5), {"type": " vine ", "side": "left"}),
    ]})
    regions = parse_via(data).images[0].regions
    assert [region_matches(r, parse_label_filter(["type=vine"])) for r in regions] == [True, True, False, False, True]
    both = parse_label_filter(["type=vine", "type=grass", "side=left"])
    assert both == {"type": frozenset({"vine", "grass"}), "side": frozenset({"left"})}
    assert [region_matches(r, both) for r in regions] == [False, False, False, False, True]
    assert all(region_matches(r, {}) for r in regions)


@pytest.mark.parametrize("spec", ["type", "=vine", "type=", ""])
def test_bad_label_filters_are_refused(spec):
    with pytest.raises(VinetrainError, match="KEY=VALUE"):
        parse_label_filter([spec])


@pytest.mark.skipif(not BALLOON.is_file(), reason="shared/via-samples not present")
def test_balloon_via1_sample_from_the_wild():
    parsed = read_via(BALLOON)
    assert parsed.flavour == "via1-json"
    assert len(parsed.images) == 11
    first = parsed.images[0]
    assert first.filename == "Screen Shot 2018-08-31 at 7.23.10 PM.png"
    assert [r.kind for r in first.regions] == ["circle", "ellipse"]
    circle, ellipse = (rasterise([r], 1280, 800).sum() for r in first.regions)
    assert circle == pytest.approx(math.pi * 40**2, rel=0.01)  # r = 40
    assert ellipse == pytest.approx(math.pi * 35 * 29, rel=0.01)  # rx = 35, ry = 29, no theta
    assert sum(not image.regions for image in parsed.images) == 1


# --- errors ------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "data, message",
    [
        ([1, 2], "not a VIA file"),
        ({"a": 1}, "not a VIA file"),
        ({"a": {"filename": "x.jpg"}}, "not a VIA file"),
        ({}, "lists no images"),
        ({"_via_img_metadata": {}}, "lists no images"),
        ({"_via_img_metadata": []}, "must be a JSON object"),
        ({"project": {}, "file": {}, "view": {}, "metadata": {}}, "lists no images"),
    ],
)
def test_structures_that_are_no_via_file_are_refused(data, message):
    with pytest.raises(VinetrainError, match=message) as info:
        parse_via(data, "f.json")
    assert str(info.value).startswith("f.json: ")


def bad_region(shape_attributes) -> dict:
    return {"k": {"filename": "a.jpg", "size": 1, "regions": [{"shape_attributes": shape_attributes}]}}


@pytest.mark.parametrize(
    "shape_attributes, message",
    [
        ({"name": "hexagon"}, "unknown shape 'hexagon'"),
        ({"name": "polygon", "all_points_x": [0, 5], "all_points_y": [0, 5]}, "2 distinct point"),
        ({"name": "polygon", "all_points_x": [0, 5, 0], "all_points_y": [0, 0, 0, 9]}, "has 3 values but"),
        ({"name": "polygon", "all_points_x": [0, 5, "x"], "all_points_y": [0, 0, 5]}, "finite numbers"),
        ({"name": "circle", "cx": 5, "cy": 5}, "circle has no `r`"),
        ({"name": "circle", "cx": 5, "cy": 5, "r": 0}, "must be positive"),
        ({"name": "rect", "x": 0, "y": 0, "width": -3, "height": 4}, "both must be positive"),
        ({"name": "ellipse", "cx": 5, "cy": 5, "rx": 3, "ry": float("nan")}, "finite numbers"),
        ({"name": "polyline", "all_points_x": [1], "all_points_y": [1]}, "at least 2"),
    ],
)
def test_bad_regions_are_named_with_file_image_and_region(shape_attributes, message):
    with pytest.raises(VinetrainError, match=message) as info:
        parse_via(bad_region(shape_attributes), "f.json")
    assert str(info.value).startswith("f.json: image 'a.jpg', region 0: ")


@pytest.mark.parametrize(
    "xy, message",
    [
        ([12, 1, 2], "unknown shape id 12"),
        ([7, 0, 0, 5, 5], "1 distinct point|2 distinct point"),
        ([7, 0, 0, 5], "odd count"),
        ([2, 0, 0, 5], "needs 4 coordinates"),
        ([9, 0, 0, 1, 1, 2, 2], "collinear"),
        (["7", 0, 0], "shape id"),
    ],
)
def test_bad_via3_regions_are_refused(xy, message):
    data = via3_project({"a.jpg": [(("point", 0, 0), {})]})
    data["metadata"]["1_r0"]["xy"] = xy
    with pytest.raises(VinetrainError, match=message) as info:
        parse_via(data, "p.json")
    assert "image 'a.jpg', region 1_r0" in str(info.value)


def test_via3_video_regions_are_refused():
    data = via3_project({"a.mp4": [(("rect", 0, 0, 5, 5), {})]})
    data["metadata"]["1_r0"]["z"] = [1.5]
    with pytest.raises(VinetrainError, match="video"):
        parse_via(data)


def test_duplicate_file_names_are_refused():
    data = via2_json({"a.jpg": [(SHAPES[1], {})]})
    data["other key"] = next(iter(data.values()))
    with pytest.raises(VinetrainError, match="'a.jpg' is listed more than once"):
        parse_via(data)


def test_malformed_json_names_the_file_and_position(tmp_path):
    path = tmp_path / "broken.json"
    path.write_text('{"a.jpg1": {"filename": "a.jpg",, }')
    with pytest.raises(VinetrainError, match=r"broken.json: not valid JSON \(line 1"):
        read_via(path)


json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-5, 500) | st.floats(allow_nan=True) | st.text(max_size=5),
    lambda children: st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=12), children, max_size=4),
    max_leaves=30,
)
via_keys = st.sampled_from(["filename", "regions", "shape_attributes", "name", "all_points_x", "all_points_y",
                            "polygon", "rect", "x", "y", "width", "height", "cx", "cy", "r", "rx", "ry",
                            "_via_img_metadata", "file", "view", "metadata", "fid_list", "fname", "vid", "xy", "av"])
via_like = st.recursive(
    st.integers(0, 9) | st.sampled_from(["polygon", "circle", "a.jpg", "1"]) | st.none(),
    lambda children: st.lists(children, max_size=4) | st.dictionaries(via_keys, children, max_size=5),
    max_leaves=40,
)


@given(st.one_of(json_values, via_like))
@settings(max_examples=300, deadline=None)
def test_any_json_either_parses_or_raises_a_clear_error(data):
    try:
        parse_via(data, "fuzz.json")
    except VinetrainError as exc:
        assert str(exc).startswith("fuzz.json: ")


# --- file names --------------------------------------------------------------------------------------------


def test_names_with_sub_folders_resolve_inside_the_images_folder(tmp_path):
    assert resolve_image(tmp_path, "day1/row 3/f.jpg", "v.json") == tmp_path / "day1" / "row 3" / "f.jpg"
    assert resolve_image(tmp_path, "day1\\f.jpg", "v.json") == tmp_path / "day1" / "f.jpg"


@pytest.mark.parametrize(
    "name, message",
    [
        ("../f.jpg", r"leaves the --images folder"),
        ("a/../../f.jpg", r"leaves the --images folder"),
        ("/etc/f.jpg", "absolute path"),
        ("C:\\data\\f.jpg", "absolute path"),
        ("\\\\server\\share\\f.jpg", "absolute path"),
        ("https://example.org/f.jpg", "is a URL"),
    ],
)
def test_names_escaping_the_images_folder_are_refused(tmp_path, name, message):
    with pytest.raises(VinetrainError, match=message) as info:
        resolve_image(tmp_path, name, "v.json")
    assert str(info.value).startswith("v.json: image ")
