"""`vinetrain pre-annotate`: the model's canopy as VIA polygons that annotate-refine reads back, holes included;
the least-sure frames, spread over the drive; bad input."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from vinetrain import preannotate as preannotate_module
from vinetrain.annotations.refine import excess_green
from vinetrain.annotations.via import read_via
from vinetrain.cli import app
from vinetrain.core.io import list_images, read_mask, read_rgb, write_rgb
from vinetrain.preannotate import PreannotateSettings, canopy_mask, canopy_polygons, clean, select_frames, uncertainty
from vinetrain.synth import SynthConfig, synth

runner = CliRunner()
WIDTH, HEIGHT = 160, 120


class GreenChannelPredictor:
    """The green channel as the canopy probability, at the frames' own size, so that a test draws what the model
    sees: a green 255 shape is sure canopy, green 128 a coin toss."""

    name, input_size, threshold = "green-channel", (HEIGHT, WIDTH), 0.5

    def predict(self, images):
        return np.asarray(images)[:, 1:2].astype(np.float32)


class ExcessGreenPredictor(GreenChannelPredictor):
    """Canopy wherever a pixel is clearly green (as tests/test_control.py's): real foliage outlines, gaps and all."""

    input_size = (240, 320)

    def predict(self, images):
        rgb = np.asarray(images).transpose(0, 2, 3, 1)
        return (excess_green(rgb) > 0.12).astype(np.float32)[:, None]


def use(monkeypatch, predictor):
    monkeypatch.setattr(preannotate_module, "load_model", lambda model, device: predictor)


def iou(a, b):
    return (a & b).sum() / (a | b).sum()


def shapes_frame():
    """A rectangle with a rectangular hole, a disc (a second blob) and a 3 x 3 speck, in green on black; and the
    canopy pre-annotation should give (the speck dropped)."""
    green = np.zeros((HEIGHT, WIDTH), np.uint8)
    green[10:60, 20:100] = 255
    green[25:40, 40:70] = 0
    cv2.circle(green, (125, 90), 20, 255, -1)
    green[100:103, 10:13] = 255
    expected = green > 0
    expected[100:103, 10:13] = False
    rgb = np.zeros((HEIGHT, WIDTH, 3), np.uint8)
    rgb[..., 1] = green
    return rgb, expected


def pre_annotate(tmp_path, images, *extra):
    out = tmp_path / "via.json"
    result = runner.invoke(app, ["pre-annotate", "model.onnx", "--images", str(images), "--out", str(out), *extra])
    return result, out


def read_back(tmp_path, via, images, *extra):
    masks = tmp_path / "masks"
    result = runner.invoke(app, ["annotate-refine", str(via), "--images", str(images), "--out", str(masks),
                                 "--no-refine", *extra])
    assert result.exit_code == 0, result.output
    return masks


def test_polygons_read_back_as_the_models_canopy_holes_kept_specks_dropped(tmp_path, monkeypatch):
    use(monkeypatch, GreenChannelPredictor())
    images = tmp_path / "images"
    rgb, expected = shapes_frame()
    write_rgb(images / "f.png", rgb)
    result, via = pre_annotate(tmp_path, images)
    assert result.exit_code == 0, result.output
    assert "2 polygon(s) on 1 frame(s)" in result.output
    masks = read_back(tmp_path, via, images, "--label", "source=model")
    back = read_mask(masks / "f.png")
    assert iou(back, expected) > 0.95
    assert not back[25:40, 40:70].any() and back[10:60, 20:100].sum() == 50 * 80 - 15 * 30  # the hole, exactly
    assert not back[100:103, 10:13].any()  # the speck: below min_area, no polygon
    assert back[90, 125] and back[90, 108] and back[90, 142]  # the disc, across


def test_every_region_is_marked_model_drawn_in_a_via2_project(tmp_path, monkeypatch):
    use(monkeypatch, GreenChannelPredictor())
    images = tmp_path / "images"
    write_rgb(images / "f.png", shapes_frame()[0])
    result, via = pre_annotate(tmp_path, images)
    assert result.exit_code == 0, result.output
    project = json.loads(via.read_text())
    assert project["_via_attributes"]["region"]["source"]["type"] == "dropdown"
    parsed = read_via(via)
    assert parsed.flavour == "via2-project"
    regions = parsed.images[0].regions
    assert len(regions) == 2 and all(r.attributes == {"type": "vine", "source": "model"} for r in regions)
    assert all(np.array_equal(r.shape.points, np.rint(r.shape.points)) for r in regions)  # VIA's whole pixels


def test_rectangles_are_exact_and_a_hole_is_cut_into_its_outline():
    mask = np.zeros((HEIGHT, WIDTH), bool)
    mask[10:60, 20:100] = True
    mask[25:40, 40:70] = False
    polygon, = canopy_polygons(mask)
    assert len(polygon) == 4 + 4 + 2  # outline, hole, back along the cut to the outline vertex it left
    corners = {tuple(p) for p in polygon.astype(int)}
    assert corners == {(20, 10), (100, 10), (100, 60), (20, 60), (40, 25), (70, 25), (70, 40), (40, 40)}
    assert canopy_polygons(mask, min_area=15 * 30 + 1)[0].shape == (4, 2)  # a hole below min_area is filled


def test_on_synthetic_foliage_the_read_back_matches_the_models_mask(tmp_path, monkeypatch):
    """With the defaults the polygons simplify the model's ragged mask; without simplification (--tolerance 0) they
    trace its cleaned version (specks and holes below min_area gone) pixel for pixel."""
    synth(tmp_path / "s", SynthConfig(sites=["baone"], frames=2, width=320, height=240, seed=1))
    images = tmp_path / "s" / "baone" / "images"
    predictor = ExcessGreenPredictor()
    use(monkeypatch, predictor)
    for name, extra in (("defaults", []), ("exact", ["--tolerance", "0"])):
        result, via = pre_annotate(tmp_path / name, images, *extra)
        assert result.exit_code == 0, result.output
        masks = read_back(tmp_path / name, via, images)
        for path in list_images(images):
            model = canopy_mask(predictor, read_rgb(path))
            back = read_mask(masks / f"{path.stem}.png")
            if name == "defaults":
                assert iou(back, model) > 0.9, path.name
            else:
                assert np.array_equal(back, clean(model, PreannotateSettings().min_area)), path.name


def test_uncertainty_peaks_at_the_models_threshold():
    assert uncertainty(np.full((4, 4), 0.9), threshold=0.9) == pytest.approx(1.0)
    assert uncertainty(np.array([0.0, 1.0]), threshold=0.9) == pytest.approx(0.0, abs=1e-9)
    # At a 0.9 threshold, 0.85 is nearly undecided and 0.5 is a fairly sure "no".
    assert uncertainty(np.array([0.85]), 0.9) > 0.99 > uncertainty(np.array([0.5]), 0.9)


def test_selection_takes_the_least_sure_frame_of_each_run():
    scores = [0.1, 0.2, 0.3, 0.9, 0.8, 0.7, 0.0, 0.4, 0.1]
    # The three least sure overall are neighbours (3, 4, 5); one per run of three spreads them.
    assert select_frames(scores, 3) == [2, 3, 7]
    assert select_frames(scores, 1) == [3]
    assert select_frames(scores, 9) == list(range(9))
    assert select_frames([0.5, 0.5, 0.5, 0.5], 2) == [0, 2]  # ties: the first


def test_select_writes_exactly_the_least_sure_spread_frames(tmp_path, monkeypatch):
    """Nine frames, canopy on the left, and on the right a grey whose probability says how unsure the model is:
    the nearer 0.5, the less sure. Frames 3-5 are the least sure overall; --select 3 takes one per run of three."""
    use(monkeypatch, GreenChannelPredictor())
    images = tmp_path / "images"
    unsure = [20, 40, 60, 125, 120, 115, 10, 80, 30]  # green level of the right half: 128 is p = 0.5
    for index, level in enumerate(unsure):
        rgb = np.zeros((HEIGHT, WIDTH, 3), np.uint8)
        rgb[:, :60, 1] = 255
        rgb[:, 80:, 1] = level
        write_rgb(images / f"frame_{index:02d}.png", rgb)
    result, via = pre_annotate(tmp_path, images, "--select", "3")
    assert result.exit_code == 0, result.output
    annotated = read_via(via).images
    assert [image.filename for image in annotated] == ["frame_02.png", "frame_03.png", "frame_07.png"]
    assert all(len(image.regions) == 1 for image in annotated)


@pytest.mark.parametrize(("setup", "args", "message"), [
    ("none", [], "images: not found"),
    ("empty", [], "no image files"),
    ("frames", ["--select", "5"], "--select 5: "),
    ("frames", ["--select", "0"], "select = 0 is out of range"),
    ("frames", ["--tolerance", "-1"], "tolerance = -1.0 is out of range"),
    ("out-exists", [], "exists (pass --overwrite"),
])
def test_bad_input_is_one_error_line_and_nothing_written(tmp_path, monkeypatch, setup, args, message):
    use(monkeypatch, GreenChannelPredictor())
    images = tmp_path / "images"
    if setup != "none":
        images.mkdir()
    if setup in ("frames", "out-exists"):
        for index in range(2):
            write_rgb(images / f"f{index}.png", shapes_frame()[0])
    if setup == "out-exists":
        (tmp_path / "via.json").write_text("{}")
    result, via = pre_annotate(tmp_path, images, *args)
    assert result.exit_code == 2
    assert "error: " in result.output and message in result.output, result.output
    assert not via.exists() or via.read_text() == "{}"


def test_a_file_that_is_no_model_and_outputs_that_would_touch_inputs_are_refused(tmp_path):
    images = tmp_path / "images"
    write_rgb(images / "f.png", shapes_frame()[0])
    before = sorted(p.name for p in images.iterdir())
    fake = tmp_path / "model.onnx"
    fake.write_text("not a model")
    for out, message in ((tmp_path / "via.json", "not an ONNX model"), (images / "via.json", "inside the input folder"),
                         (tmp_path / "via.txt", "must be a .json file")):
        result = runner.invoke(app, ["pre-annotate", str(fake), "--images", str(images), "--out", str(out)])
        assert result.exit_code == 2 and message in result.output, result.output
        assert not out.exists()
    assert sorted(p.name for p in images.iterdir()) == before
