"""annotate-refine end to end through the CLI: outputs, and every bad input giving a clear error and no output."""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner
from via_files import via1_json, via2_json

from vinetrain.annotations import write
from vinetrain.annotations.annotate import annotate_refine
from vinetrain.annotations.settings import AnnotateSettings
from vinetrain.cli import app
from vinetrain.core.errors import VinetrainWarning
from vinetrain.core.io import read_csv, read_mask, read_rgb, write_json, write_rgb

WIDTH, HEIGHT = 160, 120
BAND = np.array([[16, 32], [144, 32], [144, 88], [16, 88]])  # the rough polygon: 128 x 56 = 7168 px


def frame(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Sky over soil with 8 x 8 patches of foliage inside BAND; returns (image, true canopy mask).

    The patches sit on JPEG's 8 x 8 blocks, so compression does not blur leaf colour into the sky and soil.
    """
    image = np.zeros((HEIGHT, WIDTH, 3))
    image[: HEIGHT // 2] = (170, 200, 235)
    image[HEIGHT // 2 :] = (140, 110, 80)
    truth = np.zeros((HEIGHT, WIDTH), bool)
    truth[32:88, 16:144] = np.kron(rng.random((7, 16)) < 0.6, np.ones((8, 8))).astype(bool)
    image[truth] = (50, 120, 30)
    image += rng.normal(0, 5, image.shape)
    return np.clip(image, 0, 255).astype(np.uint8), truth


@pytest.fixture
def site(tmp_path):
    """tmp/site/images/f0..f2.jpg (f2 in a sub-folder) and tmp/site/via.json (VIA 2 project, type=vine)."""
    rng = np.random.default_rng(0)
    root = tmp_path / "site"
    annotated, truths = [], {}
    for name in ("f0.jpg", "f1.jpg", "day2/f2.jpg"):
        image, truth = frame(rng)
        path = write_rgb(root / "images" / name, image)
        annotated.append(write.AnnotatedImage(name, path.stat().st_size, [BAND]))
        truths[name] = truth
    write_json(root / "via.json", write.via2_project(annotated))
    return root, truths


def run(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


FAST = ("--components", "3", "--sample", "2000")


def test_annotate_refine_writes_masks_report_and_previews(site, tmp_path):
    root, truths = site
    out = tmp_path / "masks"
    result = run("annotate-refine", root / "via.json", "--images", root / "images", "--out", out,
                 "--label", "type=vine", "--preview", "--workers", "1", *FAST)
    assert result.exit_code == 0, result.output
    assert "wrote 3 mask(s)" in result.output
    rows = read_csv(out / "report.csv")
    assert [r["mask"] for r in rows] == ["f0.png", "f1.png", "day2/f2.png"]
    for row in rows:
        mask = read_mask(out / row["mask"])
        assert mask.shape == (HEIGHT, WIDTH)
        assert int(row["rough_px"]) == 128 * 56  # the band, rasterised exactly
        assert int(row["refined_px"]) == mask.sum()
        truth = truths[row["image"]]
        assert (mask & truth).sum() / (mask | truth).sum() > 0.95
    stored = cv2.imread(str(out / "f0.png"), cv2.IMREAD_UNCHANGED)
    assert stored.ndim == 2 and set(np.unique(stored)) == {0, 255}
    # Previews: the refined mask blended half-way to magenta over the image; the rough band's outline in yellow.
    for name in ("f0", "day2/f2"):
        image = read_rgb(root / "images" / f"{name}.jpg").astype(float)
        preview = read_rgb(out / "previews" / f"{name}.jpg").astype(float)
        mask = read_mask(out / f"{name}.png")
        inner = mask.copy()  # the mask away from the outline
        inner[30:35], inner[85:90], inner[:, 14:19], inner[:, 141:146] = False, False, False, False
        expected = 0.5 * image + 0.5 * np.array([255, 0, 255])
        assert np.abs(preview[inner] - expected[inner]).mean() < 15  # JPEG-compressed twice; untinted: 87
        outside = np.zeros_like(mask)
        outside[:24], outside[96:] = True, True  # above and below the band: untouched
        assert np.abs(preview[outside] - image[outside]).mean() < 3
        assert (preview[32, 40:120] > (200, 200, -1)).all(axis=1).mean() > 0.8  # the band's top edge: yellow


def test_no_refine_keeps_the_polygons_as_drawn_and_two_workers_agree(site, tmp_path):
    root, _ = site
    one = annotate_refine(root / "via.json", root / "images", tmp_path / "a", AnnotateSettings(refine=False))
    two = annotate_refine(root / "via.json", root / "images", tmp_path / "b", AnnotateSettings(refine=False, workers=2))
    assert one == two
    assert all(r["refined_px"] == r["rough_px"] == 7168 for r in one)
    np.testing.assert_array_equal(read_mask(tmp_path / "a" / "f0.png")[32:88, 16:144], True)


def test_shared_model_refines_every_image(site, tmp_path):
    root, truths = site
    rows = annotate_refine(root / "via.json", root / "images", tmp_path / "out", AnnotateSettings(shared=True))
    for row in rows:
        mask, truth = read_mask(tmp_path / "out" / row["mask"]), truths[row["image"]]
        assert (mask & truth).sum() / (mask | truth).sum() > 0.95


def test_image_size_is_read_from_the_image_not_assumed(tmp_path):
    write_rgb(tmp_path / "img" / "wide.png", np.zeros((50, 300, 3), np.uint8))
    write_json(tmp_path / "v.json", via1_json({"wide.png": [(("circle", 150, 25, 20), {})]}))
    (row,) = annotate_refine(tmp_path / "v.json", tmp_path / "img", tmp_path / "out", AnnotateSettings(refine=False))
    assert (row["width"], row["height"]) == (300, 50)
    assert read_mask(tmp_path / "out" / "wide.png").shape == (50, 300)
    assert row["rough_px"] == pytest.approx(math.pi * 400, rel=0.03)


def test_points_only_count_with_a_radius_and_polylines_use_the_line_width(tmp_path):
    write_rgb(tmp_path / "img" / "a.png", np.zeros((100, 200, 3), np.uint8))
    regions = [(("point", 50, 50), {}), (("polyline", [20, 180], [80, 80]), {})]
    write_json(tmp_path / "v.json", via2_json({"a.png": regions}))
    (row,) = annotate_refine(tmp_path / "v.json", tmp_path / "img", tmp_path / "o1",
                             AnnotateSettings(refine=False, line_width=4))
    assert row["rough_px"] == pytest.approx(160 * 4 + math.pi * 4, rel=0.02)
    (row,) = annotate_refine(
        tmp_path / "v.json", tmp_path / "img", tmp_path / "o2",
        AnnotateSettings(refine=False, line_width=4, point_radius=10),
    )
    assert row["rough_px"] == pytest.approx(160 * 4 + math.pi * 4 + math.pi * 100, rel=0.02)


def test_images_without_regions_get_no_mask_and_filtered_out_regions_an_empty_one(tmp_path):
    for name in ("a.png", "b.png", "c.png"):
        write_rgb(tmp_path / "img" / name, np.zeros((40, 40, 3), np.uint8))
    images = {
        "a.png": [(("rect", 0, 0, 10, 10), {"type": "vine"})],
        "b.png": [(("rect", 0, 0, 10, 10), {"type": "post"})],
        "c.png": [],
    }
    write_json(tmp_path / "v.json", via2_json(images))
    with pytest.warns(VinetrainWarning, match=r"1 image\(s\) without regions get no mask: 'c.png'"):
        rows = annotate_refine(tmp_path / "v.json", tmp_path / "img", tmp_path / "out",
                               AnnotateSettings(refine=False, labels=["type=vine"]))
    assert [(r["image"], r["rough_px"]) for r in rows] == [("a.png", 100), ("b.png", 0)]
    assert not (tmp_path / "out" / "c.png").exists()


def test_points_outside_the_image_are_clipped_with_a_warning(site, tmp_path):
    root, _ = site
    data = json.loads((root / "via.json").read_text())
    entry = next(iter(data["_via_img_metadata"].values()))
    entry["regions"][0]["shape_attributes"]["all_points_x"] = [-40, 144, 144, -40]
    (root / "via.json").write_text(json.dumps(data))
    result = run("annotate-refine", root / "via.json", "--images", root / "images", "--out", tmp_path / "o",
                 "--no-refine")
    assert result.exit_code == 0, result.output
    assert "warning:" in result.output and "'f0.jpg': region(s) 0 reach outside the image" in result.output
    assert read_csv(tmp_path / "o" / "report.csv")[0]["rough_px"] == str(144 * 56)


# --- bad input: a clear message naming the file, exit status 2, nothing written ----------------------------


def check_refused(args, out, *needles):
    result = run("annotate-refine", *args, "--out", out)
    assert result.exit_code == 2, result.output
    assert result.output.startswith("error: "), result.output
    for needle in needles:
        assert needle in result.output, result.output
    assert not out.exists()
    assert not list(out.parent.glob(f".{out.name}.partial-*"))


def test_malformed_json(site, tmp_path):
    root, _ = site
    (root / "via.json").write_text('{"_via_img_metadata": {')
    check_refused([root / "via.json", "--images", root / "images"], tmp_path / "o", "via.json: not valid JSON")


def test_json_that_is_no_via_file(site, tmp_path):
    root, _ = site
    (root / "via.json").write_text('{"images": [], "annotations": []}')
    check_refused([root / "via.json", "--images", root / "images"], tmp_path / "o", "via.json: not a VIA file")


def test_empty_via_file(site, tmp_path):
    root, _ = site
    (root / "via.json").write_text("{}")
    check_refused([root / "via.json", "--images", root / "images"], tmp_path / "o", "lists no images")


def test_via_file_without_any_region(site, tmp_path):
    root, _ = site
    write_json(root / "via.json", via2_json({"f0.jpg": []}))
    check_refused([root / "via.json", "--images", root / "images"], tmp_path / "o", "has a region; nothing to do")


def test_unknown_shape_and_short_polygon(site, tmp_path):
    root, _ = site
    write_json(root / "via.json", {"f0.jpg1": {"filename": "f0.jpg", "size": 1, "regions": [
        {"shape_attributes": {"name": "freehand"}, "region_attributes": {}}]}})
    check_refused([root / "via.json", "--images", root / "images"], tmp_path / "o",
                  "image 'f0.jpg', region 0: unknown shape 'freehand'")
    write_json(root / "via.json", via2_json({"f0.jpg": [(("polygon", [1, 5], [1, 5]), {})]}))
    check_refused([root / "via.json", "--images", root / "images"], tmp_path / "o",
                  "polygon has 2 distinct point(s); at least 3 are needed")


def test_missing_and_unreadable_images(site, tmp_path):
    root, _ = site
    (root / "images" / "f1.jpg").unlink()
    check_refused([root / "via.json", "--images", root / "images"], tmp_path / "o",
                  "1 annotated image(s) not found in", "'f1.jpg'")
    (root / "images" / "f1.jpg").write_bytes(b"not a jpeg at all")
    check_refused([root / "via.json", "--images", root / "images", "--workers", "2"], tmp_path / "o",
                  "f1.jpg: not a readable image")
    check_refused([root / "via.json", "--images", root / "nowhere"], tmp_path / "o", "images folder not found")


def test_names_escaping_the_images_folder(site, tmp_path):
    root, _ = site
    write_json(root / "via.json", via2_json({"../via.json": [(("rect", 0, 0, 5, 5), {})]}))
    check_refused([root / "via.json", "--images", root / "images"], tmp_path / "o", "leaves the --images folder")


def test_label_that_matches_nothing(site, tmp_path):
    root, _ = site
    check_refused([root / "via.json", "--images", root / "images", "--label", "type=grass"], tmp_path / "o",
                  "no region matches type=grass", "type='vine'")
    check_refused([root / "via.json", "--images", root / "images", "--label", "grass"], tmp_path / "o", "KEY=VALUE")


def test_existing_output_folder_is_kept_unless_overwrite(site, tmp_path):
    root, _ = site
    out = tmp_path / "o"
    (out / "keep.txt").parent.mkdir()
    (out / "keep.txt").write_text("mine")
    args = [root / "via.json", "--images", root / "images", "--out", out, "--no-refine"]
    result = run("annotate-refine", *args)
    assert result.exit_code == 2 and "not empty (pass --overwrite" in result.output
    assert (out / "keep.txt").read_text() == "mine"
    result = run("annotate-refine", *args, "--overwrite")  # nor with it: annotate-refine did not write it
    assert result.exit_code == 2 and "holds files vinetrain did not write" in result.output, result.output
    assert (out / "keep.txt").read_text() == "mine"
    (out / "keep.txt").unlink()
    assert run("annotate-refine", *args).exit_code == 0
    (out / "stale.png").write_bytes(b"left in the earlier run's folder")
    result = run("annotate-refine", *args, "--overwrite")
    assert result.exit_code == 0, result.output
    assert not (out / "stale.png").exists()
    assert [r["mask"] for r in read_csv(out / "report.csv")] == ["f0.png", "f1.png", "day2/f2.png"]
    np.testing.assert_array_equal(read_mask(out / "f0.png"), np.pad(np.ones((56, 128), bool), ((32, 32), (16, 16))))


def test_output_folder_holding_the_inputs_is_refused(site):
    root, _ = site
    result = run("annotate-refine", root / "via.json", "--images", root / "images", "--out", root, "--overwrite")
    assert result.exit_code == 2 and "contains the input" in result.output
    assert (root / "images" / "f0.jpg").is_file()


def test_help_texts_describe_every_data_command():
    import typer.main

    commands = typer.main.get_command(app).commands
    for command in ("extract-frames", "annotate-refine", "build-dataset"):
        result = CliRunner().invoke(app, [command, "--help"], env={"COLUMNS": "250"})
        assert result.exit_code == 0, result.output
        assert commands[command].help.split()[0] in result.output  # the command's own description
        for param in commands[command].params:
            if param.param_type_name != "option" or param.hidden:
                continue
            assert param.opts[0] in result.output, (command, param.opts)
            assert param.help, (command, param.opts, "has no help text")


BALLOON = Path(__file__).resolve().parents[2] / "shared" / "via-samples" / "balloon_via1_export.json"


@pytest.mark.skipif(not BALLOON.is_file(), reason="shared/via-samples not present")
def test_balloon_via1_export_on_blank_1280x800_images(tmp_path):
    regions = {}
    for entry in json.loads(BALLOON.read_text()).values():
        write_rgb(tmp_path / "img" / entry["filename"], np.zeros((800, 1280, 3), np.uint8))
        regions[entry["filename"]] = [r["shape_attributes"] for r in entry["regions"].values()]
    with pytest.warns(VinetrainWarning, match="1 image"):  # one image of the sample has no region
        rows = annotate_refine(BALLOON, tmp_path / "img", tmp_path / "out", AnnotateSettings(refine=False, workers=2))
    assert len(rows) == 10
    for row in rows:
        shapes = regions[row["image"]]
        expected = sum(math.pi * s["r"] ** 2 if s["name"] == "circle" else math.pi * s["rx"] * s["ry"] for s in shapes)
        assert row["rough_px"] == pytest.approx(expected, rel=0.01)  # its circles and ellipses do not overlap
        assert read_mask(tmp_path / "out" / row["mask"]).shape == (800, 1280)


CONFIG = Path(__file__).resolve().parents[1] / "configs" / "refine.yaml"


def test_refine_config_file_holds_the_defaults_and_options_override_it(site, tmp_path):
    from vinetrain.annotations.refine import RefineSettings
    from vinetrain.core.config import load_config

    assert load_config(RefineSettings, CONFIG) == RefineSettings()
    root, _ = site
    config = tmp_path / "r.yaml"
    # On these clean frames the mixture's settings hardly change a mask, the clean-up and edge growth do.
    config.write_text("components: 3\nsample: 2000\ncolor_space: lab\ncleanup: 5\ngrow_steps: 0\n")
    result = run("annotate-refine", root / "via.json", "--images", root / "images", "--out", tmp_path / "o",
                 "--config", config, "--grow-steps", "10")
    assert result.exit_code == 0, result.output
    # The masks of the file's settings with the option's edge growth, as through the API: not those of the file
    # alone (the option lost), nor those without the file's clean-up (the file lost).
    base = {"components": 3, "sample": 2000, "color_space": "lab"}
    masks = {}
    for name, changes in (("both", {"cleanup": 5, "grow_steps": 10}), ("file", {"cleanup": 5, "grow_steps": 0}),
                          ("option", {"cleanup": 0, "grow_steps": 10})):
        rows = annotate_refine(root / "via.json", root / "images", tmp_path / name,
                               AnnotateSettings(**base, **changes))
        masks[name] = [(tmp_path / name / row["mask"]).read_bytes() for row in rows]
    assert [(tmp_path / "o" / r["mask"]).read_bytes() for r in read_csv(tmp_path / "o" / "report.csv")] == \
        masks["both"]
    assert masks["both"] != masks["file"] and masks["both"] != masks["option"]
    config.write_text("components: 3\nshade: 2\n")
    check_refused([root / "via.json", "--images", root / "images", "--config", config], tmp_path / "o2",
                  "r.yaml: unknown key(s) shade")
    config.write_text("color_space: xyz\n")
    check_refused([root / "via.json", "--images", root / "images", "--config", config], tmp_path / "o2",
                  "r.yaml: ", "color_space")


def test_parallel_refinement_gives_the_serial_masks_byte_for_byte(site, tmp_path):
    root, _ = site
    serial = annotate_refine(root / "via.json", root / "images", tmp_path / "serial")
    parallel = annotate_refine(root / "via.json", root / "images", tmp_path / "parallel", AnnotateSettings(workers=2))
    assert serial == parallel
    assert any(r["refined_px"] < r["rough_px"] for r in serial)  # refinement did remove background
    for row in serial:
        assert (tmp_path / "serial" / row["mask"]).read_bytes() == (tmp_path / "parallel" / row["mask"]).read_bytes()
