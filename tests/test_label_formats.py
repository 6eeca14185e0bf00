"""annotate-refine reads COCO, CVAT 1.1, LabelMe, Supervisely, Label Studio and mask folders, each written here by
its format's published layout; pre-annotate writes COCO, CVAT and Label Studio; malformed files fail cleanly."""

from __future__ import annotations

import base64
import json
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_bad_input import check_clean_failure
from typer.testing import CliRunner

from vinetrain.annotations.raster import rasterise
from vinetrain.annotations.rle import coco_counts, coco_decode, coco_string_decode, coco_string_encode
from vinetrain.annotations.via import Polygon, Region
from vinetrain.cli import app
from vinetrain.core.io import read_mask, write_rgb

WIDTH, HEIGHT = 80, 60
POLYGON = np.array([[10, 8], [50, 5], [62, 40], [30, 52], [6, 30]], dtype=np.float64)
runner = CliRunner()


def polygon_mask(points: np.ndarray = POLYGON) -> np.ndarray:
    return rasterise([Region(Polygon(points), "polygon")], WIDTH, HEIGHT)


def blob() -> np.ndarray:
    """A ragged mask no polygon gives: what brushes and bitmaps hold."""
    yy, xx = np.mgrid[:HEIGHT, :WIDTH]
    return ((xx - 55) ** 2 + (yy - 25) ** 2 < 15**2) & ((xx + yy) % 7 != 0)


@pytest.fixture
def images(tmp_path) -> Path:
    folder = tmp_path / "images"
    write_rgb(folder / "f.png", np.full((HEIGHT, WIDTH, 3), 90, np.uint8))
    return folder


def refine(tmp_path, labels, images, *extra) -> np.ndarray:
    out = tmp_path / "masks"
    done = runner.invoke(app, ["annotate-refine", str(labels), "--images", str(images), "--out", str(out),
                               "--no-refine", *extra])
    assert done.exit_code == 0, done.output
    return read_mask(out / "f.png")


def iou(a: np.ndarray, b: np.ndarray) -> float:
    return (a & b).sum() / (a | b).sum()


def rows_runs(mask: np.ndarray, order: str) -> list[int]:
    """Alternating runs of 0 and 1, starting with 0, in row (C) or column (F) order: written here, by hand."""
    flat = mask.reshape(-1, order=order).astype(int)
    runs, current, length = [], 0, 0
    for value in flat:
        if value == current:
            length += 1
        else:
            runs.append(length)
            current, length = value, 1
    runs.append(length)
    return runs


# --- COCO -----------------------------------------------------------------------------------------------------

def test_coco_compressed_rle_codec_against_hand_worked_strings():
    # pycocotools' rleToString, by hand: 0 -> '0', 5 -> '5', 3 -> '3' (the first three counts are stored as they
    # are); 100000 - 5 = 99995 = groups 27, 20, 1, 3 (5 bits, least significant first) -> 'k', 'd', 'Q', '3';
    # 2 - 3 = -1 -> the group 31 with its sign bit -> 'O'.
    assert coco_string_encode([0, 5, 3, 100000, 2]) == "053kdQ3O"
    assert coco_string_decode("053kdQ3O") == [0, 5, 3, 100000, 2]


@settings(max_examples=80, deadline=None)
@given(st.integers(1, 12), st.integers(1, 12), st.data())
def test_coco_rle_round_trips(height, width, data):
    mask = np.array(data.draw(st.lists(st.booleans(), min_size=height * width, max_size=height * width)))
    mask = mask.reshape(height, width)
    counts = coco_counts(mask)
    assert counts == rows_runs(mask, "F")
    assert coco_string_decode(coco_string_encode(counts)) == counts
    np.testing.assert_array_equal(coco_decode(counts, height, width), mask)


def coco_file(path: Path, segmentation) -> Path:
    path.write_text(json.dumps({
        "images": [{"id": 7, "file_name": "f.png", "width": WIDTH, "height": HEIGHT}],
        "annotations": [{"id": 1, "image_id": 7, "category_id": 3, "segmentation": segmentation, "iscrowd": 0,
                         "bbox": [0, 0, 1, 1], "area": 1},
                        {"id": 2, "image_id": 7, "category_id": 4, "bbox": [0, 0, 20, 10], "iscrowd": 0}],
        "categories": [{"id": 3, "name": "vine"}, {"id": 4, "name": "pole"}],
    }))
    return path


@pytest.mark.parametrize("form", ["polygon", "rle", "compressed"])
def test_coco_polygons_rle_and_compressed_rle(tmp_path, images, form):
    truth = polygon_mask() if form == "polygon" else blob()
    runs = rows_runs(truth, "F")
    segmentation = {"polygon": [POLYGON.reshape(-1).tolist()], "rle": {"size": [HEIGHT, WIDTH], "counts": runs},
                    "compressed": {"size": [HEIGHT, WIDTH], "counts": coco_string_encode(runs)}}[form]
    labels = coco_file(tmp_path / "coco.json", segmentation)
    mask = refine(tmp_path, labels, images, "--label", "category=vine")
    assert iou(mask, truth) >= 0.99
    both = refine(tmp_path, labels, images, "--overwrite")  # no filter: the pole's box too
    assert both[:10, :20].all() and iou(both & ~mask, np.pad(np.ones((10, 20), bool), ((0, 50), (0, 60)))) > 0.5


# --- CVAT -----------------------------------------------------------------------------------------------------

def test_cvat_polygon_box_and_mask(tmp_path, images):
    brush = blob()[10:40, 40:70]
    points = ";".join(f"{x:g},{y:g}" for x, y in POLYGON)
    rle = ", ".join(map(str, rows_runs(brush, "C")))
    (tmp_path / "cvat.xml").write_text(f"""<?xml version="1.0" encoding="utf-8"?>
<annotations>
  <version>1.1</version>
  <meta><task><name>rows</name></task></meta>
  <image id="0" name="f.png" width="{WIDTH}" height="{HEIGHT}">
    <polygon label="vine" source="manual" occluded="0" points="{points}" z_order="0">
      <attribute name="source">person</attribute>
    </polygon>
    <box label="pole" source="manual" occluded="0" xtl="0" ytl="50" xbr="10" ybr="60" z_order="0"/>
    <mask label="vine" source="manual" occluded="0" rle="{rle}" left="40" top="10" width="30" height="30"
          z_order="0"/>
  </image>
</annotations>
""")
    truth = polygon_mask() | np.pad(brush, ((10, 20), (40, 10)))
    assert iou(refine(tmp_path, tmp_path / "cvat.xml", images, "--label", "label=vine"), truth) >= 0.99
    only = refine(tmp_path, tmp_path / "cvat.xml", images, "--label", "source=person", "--overwrite")
    assert iou(only, polygon_mask()) >= 0.99


# --- LabelMe --------------------------------------------------------------------------------------------------

def png_base64(mask: np.ndarray) -> str:
    return base64.b64encode(cv2.imencode(".png", mask.astype(np.uint8) * 255)[1].tobytes()).decode()


def test_labelme_folder_polygon_rectangle_and_mask(tmp_path, images):
    brush = blob()[10:40, 40:70]
    folder = tmp_path / "labelme"
    folder.mkdir()
    (folder / "f.json").write_text(json.dumps({
        "version": "5.4.1", "flags": {}, "imagePath": "../images/f.png", "imageData": None,
        "imageHeight": HEIGHT, "imageWidth": WIDTH,
        "shapes": [
            {"label": "vine", "points": POLYGON.tolist(), "group_id": None, "shape_type": "polygon", "flags": {}},
            {"label": "vine", "points": [[40, 10], [69, 39]], "shape_type": "mask", "mask": png_base64(brush)},
            {"label": "pole", "points": [[0, 50], [10, 60]], "shape_type": "rectangle"},
        ]}))
    (folder / "notes.json").write_text("{}")  # another JSON beside: not LabelMe's, left alone
    truth = polygon_mask() | np.pad(brush, ((10, 20), (40, 10)))
    assert iou(refine(tmp_path, folder, images, "--label", "label=vine"), truth) >= 0.99


# --- Supervisely ----------------------------------------------------------------------------------------------

def supervisely_bitmap(mask: np.ndarray) -> str:
    """As the Supervisely SDK stores a bitmap: base64 of zlib of a PNG whose alpha is the mask."""
    rgba = np.zeros((*mask.shape, 4), np.uint8)
    rgba[mask] = 255
    return base64.b64encode(zlib.compress(cv2.imencode(".png", rgba)[1].tobytes())).decode()


def test_supervisely_project_polygon_with_a_hole_and_a_bitmap(tmp_path, images):
    project = tmp_path / "project"
    (project / "ds0" / "ann").mkdir(parents=True)
    (project / "meta.json").write_text(json.dumps({"classes": [{"title": "vine", "shape": "polygon",
                                                               "color": "#00FF00"}], "tags": []}))
    hole = np.array([[25, 20], [40, 20], [40, 35], [25, 35]], dtype=np.float64)
    brush = blob()[10:40, 40:70]
    (project / "ds0" / "ann" / "f.png.json").write_text(json.dumps({
        "description": "", "tags": [], "size": {"height": HEIGHT, "width": WIDTH},
        "objects": [
            {"id": 1, "classTitle": "vine", "geometryType": "polygon", "tags": [],
             "points": {"exterior": POLYGON.tolist(), "interior": [hole.tolist()]}},
            {"id": 2, "classTitle": "vine", "geometryType": "bitmap", "tags": [],
             "bitmap": {"data": supervisely_bitmap(brush), "origin": [40, 10]}},
        ]}))
    truth = (polygon_mask() & ~polygon_mask(hole)) | np.pad(brush, ((10, 20), (40, 10)))
    mask = refine(tmp_path, project, images)
    assert iou(mask, truth) >= 0.99 and not mask[22:33, 27:38].any()


# --- Label Studio ---------------------------------------------------------------------------------------------

def rle_pack(values: np.ndarray) -> list[int]:
    """label-studio-converter's brush RLE, written here from its bit layout: runs of one value as repeat blocks,
    the rest as literal blocks, run lengths in 3-, 4-, 8- or 16-bit fields."""
    sizes = [3, 4, 8, 16]
    bits = f"{len(values):032b}" + f"{8 - 1:05b}" + "".join(f"{s - 1:04b}" for s in sizes)
    i = 0
    while i < len(values):
        j = i
        while j < len(values) and values[j] == values[i] and j - i < 1 << 16:
            j += 1
        if j - i >= 3:
            field = next(k for k, s in enumerate(sizes) if j - i - 1 < 1 << s)
            bits += "1" + f"{field:02b}" + f"{j - i - 1:0{sizes[field]}b}" + f"{values[i]:08b}"
        else:
            bits += "0" + "00" + f"{j - i - 1:03b}" + "".join(f"{v:08b}" for v in values[i:j])
        i = j
    bits += "0" * (-len(bits) % 8)
    return [int(bits[k : k + 8], 2) for k in range(0, len(bits), 8)]


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 9), st.integers(1, 9), st.data())
def test_labelstudio_brush_rle_decodes_what_rle_pack_writes(height, width, data):
    from vinetrain.annotations.rle import labelstudio_decode

    mask = np.array(data.draw(st.lists(st.booleans(), min_size=height * width, max_size=height * width)))
    rgba = np.zeros((height, width, 4), np.uint8)
    rgba[mask.reshape(height, width)] = data.draw(st.sampled_from([[255, 0, 0, 255], [0, 0, 0, 1]]))
    np.testing.assert_array_equal(labelstudio_decode(rle_pack(rgba.reshape(-1)), height, width),
                                  mask.reshape(height, width))


def test_labelstudio_polygons_rectangles_and_brushes(tmp_path, images):
    brush = blob()
    rgba = np.zeros((HEIGHT, WIDTH, 4), np.uint8)
    rgba[brush] = [0, 255, 0, 255]
    percent = POLYGON / [WIDTH, HEIGHT] * 100
    common = {"original_width": WIDTH, "original_height": HEIGHT, "image_rotation": 0, "from_name": "label",
              "to_name": "image"}
    (tmp_path / "ls.json").write_text(json.dumps([{
        "id": 1, "data": {"image": "/data/upload/1/f.png"},
        "annotations": [{"id": 1, "result": [
            {"id": "a", "type": "polygonlabels", **common, "value": {"points": percent.tolist(),
                                                                      "polygonlabels": ["vine"]}},
            {"id": "b", "type": "brushlabels", **common, "value": {"format": "rle", "rle": rle_pack(rgba.reshape(-1)),
                                                                    "brushlabels": ["vine"]}},
            {"id": "c", "type": "rectanglelabels", **common, "value": {"x": 0, "y": 50 / 0.6, "width": 12.5,
                                                                        "height": 10 / 0.6, "rotation": 0,
                                                                        "rectanglelabels": ["pole"]}},
        ]}]}]))
    assert iou(refine(tmp_path, tmp_path / "ls.json", images, "--label", "label=vine"), polygon_mask() | brush) >= 0.99
    pole = refine(tmp_path, tmp_path / "ls.json", images, "--label", "label=pole", "--overwrite")
    assert pole.sum() == 10 * 10 and pole[50:60, :10].all()


# --- mask folders ---------------------------------------------------------------------------------------------

def test_a_folder_of_binary_masks(tmp_path, images):
    (tmp_path / "given").mkdir()
    cv2.imwrite(str(tmp_path / "given" / "f.png"), blob().astype(np.uint8))  # 0/1
    np.testing.assert_array_equal(refine(tmp_path, tmp_path / "given", images), blob())


# --- pre-annotate -> annotate-refine --------------------------------------------------------------------------

@pytest.mark.parametrize(("label_format", "suffix"), [("via", "json"), ("coco", "json"), ("cvat", "xml"),
                                                      ("labelstudio", "json")])
def test_pre_annotate_writes_each_format_and_reads_back_the_same_masks(tmp_path, monkeypatch, label_format, suffix):
    from test_preannotate import ExcessGreenPredictor, shapes_frame, use

    use(monkeypatch, ExcessGreenPredictor())
    frames = tmp_path / "frames"
    rgb, _ = shapes_frame()
    write_rgb(frames / "a.png", rgb)
    write_rgb(frames / "b.png", rgb[:, ::-1].copy())
    masks = {}
    for name in dict.fromkeys(("via", label_format)):
        labels = tmp_path / f"{name}.{'xml' if name == 'cvat' else 'json'}"
        done = runner.invoke(app, ["pre-annotate", "model.onnx", "--images", str(frames), "--out", str(labels),
                                   "--format", name])
        assert done.exit_code == 0, done.output
        out = tmp_path / f"masks-{name}"
        done = runner.invoke(app, ["annotate-refine", str(labels), "--images", str(frames), "--out", str(out),
                                   "--no-refine"])
        assert done.exit_code == 0, done.output
        masks[name] = [read_mask(out / f"{stem}.png") for stem in ("a", "b")]
    for via_mask, other in zip(masks["via"], masks[label_format], strict=True):
        assert via_mask.any() and iou(via_mask, other) >= 0.99
    wrong = tmp_path / "x.json"
    assert "must be a .xml" in check_clean_failure(["pre-annotate", "m.onnx", "--images", str(frames), "--out",
                                                    str(wrong.with_suffix(".json")), "--format", "cvat"], wrong)


# --- what is not a label file ---------------------------------------------------------------------------------

MALFORMED = {
    "coco-category": ("coco.json", json.dumps({"images": [{"id": 1, "file_name": "f.png"}], "categories": [],
                                               "annotations": [{"id": 1, "image_id": 1, "category_id": 9}]}),
                      "category_id 9"),
    "coco-rle": ("coco.json", json.dumps({"images": [{"id": 1, "file_name": "f.png"}],
                                          "categories": [{"id": 1, "name": "vine"}],
                                          "annotations": [{"id": 1, "image_id": 1, "category_id": 1,
                                                           "segmentation": {"size": [60, 80], "counts": [5, 5]}}]}),
                 "the runs cover 10 pixels"),
    "coco-string": ("coco.json", json.dumps({"images": [{"id": 1, "file_name": "f.png"}],
                                             "categories": [{"id": 1, "name": "vine"}],
                                             "annotations": [{"id": 1, "image_id": 1, "category_id": 1,
                                                              "segmentation": {"size": [60, 80], "counts": "0k"}}]}),
                    "middle of a number"),
    "cvat-xml": ("c.xml", "<annotations><image name='f.png'><polygon points='1,2;3'/></image>", "not well-formed"),
    "cvat-points": ("c.xml", "<annotations><image name='f.png' width='80' height='60'><polygon label='v' "
                    "points='1,2;3,4'/></image></annotations>", "3 or more"),
    "cvat-root": ("c.xml", "<svg></svg>", "not CVAT's <annotations>"),
    "labelme": ("l.json", json.dumps({"shapes": [{"label": "v", "points": [[1, 2]], "shape_type": "polygon"}],
                                      "imagePath": "f.png"}), "3 or more points"),
    "labelstudio": ("ls.json", json.dumps([{"data": {"image": "f.png"}, "annotations": [{"result": [
        {"type": "brushlabels", "original_width": 80, "original_height": 60,
         "value": {"format": "rle", "rle": [0, 0, 0, 5]}}]}]}]), "values, but a 80x60 RGBA image"),
    "unknown-json": ("u.json", json.dumps([1, 2, 3]), "a JSON list of 3 item(s)"),
    "unknown-keys": ("u.json", json.dumps({"frames": [], "labels": {}}), "the keys 'frames', 'labels'"),
    "via-region": ("v.json", json.dumps({"f.png1": {"filename": "f.png", "size": 1, "regions": [
        {"shape_attributes": {"name": "polygon", "all_points_x": [1], "all_points_y": [1]}}]}}), "region 0"),
}


@pytest.mark.parametrize("case", MALFORMED)
def test_malformed_label_files_one_error_line_nothing_written(tmp_path, images, case):
    name, text, message = MALFORMED[case]
    (tmp_path / name).write_text(text)
    out = tmp_path / "out"
    line = check_clean_failure(["annotate-refine", str(tmp_path / name), "--images", str(images), "--out", str(out),
                                "--no-refine"], out)
    assert message in line, line


def test_malformed_folders_and_forced_formats(tmp_path, images):
    out = tmp_path / "out"
    (tmp_path / "odd").mkdir()
    (tmp_path / "odd" / "readme.txt").write_text("hello")
    (tmp_path / "odd" / "sub").mkdir()
    line = check_clean_failure(["annotate-refine", str(tmp_path / "odd"), "--images", str(images), "--out", str(out)],
                               out)
    assert "found readme.txt, sub/" in line and "Supervisely" in line
    project = tmp_path / "sly"
    (project / "ds" / "ann").mkdir(parents=True)
    (project / "meta.json").write_text(json.dumps({"classes": []}))
    (project / "ds" / "ann" / "f.png.json").write_text(json.dumps({"objects": [
        {"classTitle": "vine", "geometryType": "bitmap", "bitmap": {"data": "not base64!", "origin": [0, 0]}}]}))
    line = check_clean_failure(["annotate-refine", str(project), "--images", str(images), "--out", str(out)], out)
    assert "zlib-compressed PNG" in line
    coco = coco_file(tmp_path / "coco.json", [POLYGON.reshape(-1).tolist()])
    for label_format, message in (("labelstudio", "not a labelstudio file"), ("masks", "give the folder"),
                                  ("paint", "choose one of")):
        line = check_clean_failure(["annotate-refine", str(coco), "--images", str(images), "--out", str(out),
                                    "--format", label_format], out)
        assert message in line, line
