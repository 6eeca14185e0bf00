"""`vinetrain synth`: layout on disk, determinism, rough polygons, drives, refusal to overwrite."""

from __future__ import annotations

import dataclasses
import hashlib
import math

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from vinetrain.annotations.raster import rasterise
from vinetrain.annotations.via import read_via
from vinetrain.cli import app
from vinetrain.core import paper
from vinetrain.core.io import MARKER, read_csv, read_depth, read_json, read_mask, read_rgb
from vinetrain.synth import WALKING_SPEED, SynthConfig, plan_drive, site_world, synth
from vinetrain.world import photo
from vinetrain.world.annotator import outline

runner = CliRunner()


def tree_digest(root):
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


@pytest.fixture(scope="module")
def issue_example(tmp_path_factory):
    """The command of the issue, at the default 640x480."""
    out = tmp_path_factory.mktemp("synth") / "s"
    result = runner.invoke(app, ["synth", str(out), "--sites", "a,b", "--frames", "4", "--seed", "1"])
    assert result.exit_code == 0, result.output
    return out


def test_layout_of_the_issue_example(issue_example):
    out = issue_example
    assert read_json(out / "synth.json")["seed"] == 1
    for site in ("a", "b"):
        stems = {f"{site}_{o}_{i:04d}" for o in paper.ORIENTATIONS for i in range(4)}
        assert {p.stem for p in (out / site / "images").glob("*.jpg")} == stems
        assert {p.stem for p in (out / site / "depth").glob("*.png")} == stems
        assert {p.stem for p in (out / site / "masks").glob("*.png")} == stems
        rgb = read_rgb(out / site / "images" / f"{site}_centre_0000.jpg")
        assert rgb.shape == (480, 640, 3)
        raw_depth = cv2.imread(str(out / site / "depth" / f"{site}_centre_0000.png"), cv2.IMREAD_UNCHANGED)
        assert raw_depth.dtype == np.uint16 and raw_depth.max() <= 10_000
        mask = cv2.imread(str(out / site / "masks" / f"{site}_centre_0000.png"), cv2.IMREAD_UNCHANGED)
        assert set(np.unique(mask)) <= {0, 255}

        manifest = read_csv(out / site / "manifest.csv")
        assert len(manifest) == 12
        assert list(manifest[0]) == [
            "file",
            "site",
            "orientation",
            "sequence_index",
            "x",
            "y",
            "yaw",
            "lateral_offset",
            "heading_error",
        ]

        via = read_json(out / site / "via.json")
        assert set(via) == {"_via_settings", "_via_img_metadata", "_via_attributes"}
        assert len(via["_via_img_metadata"]) == 12
        for key, entry in via["_via_img_metadata"].items():
            size = (out / site / "images" / entry["filename"]).stat().st_size
            assert key == f"{entry['filename']}{size}" and entry["size"] == size
            assert entry["regions"], f"no polygon for {entry['filename']}"
            for region in entry["regions"]:
                assert region["shape_attributes"]["name"] == "polygon"
                assert region["region_attributes"] == {"type": "vine"}


def test_rough_polygons_cover_the_canopy_and_are_coarser(issue_example):
    # Measured through the production VIA reader and rasteriser, as annotate-refine will see the polygons.
    coverage, growth, ious = [], [], []
    for image in read_via(issue_example / "a" / "via.json").images:
        truth = read_mask(issue_example / "a" / "masks" / image.filename.replace(".jpg", ".png"))
        rough = rasterise(image.regions, truth.shape[1], truth.shape[0])
        coverage.append((rough & truth).sum() / truth.sum())
        growth.append(rough.sum() / truth.sum())
        ious.append((rough & truth).sum() / (rough | truth).sum())
    assert min(coverage) > 0.93 and np.mean(coverage) > 0.96
    assert np.mean(growth) > 1.25
    assert np.mean(ious) < 0.8


def test_frames_form_a_drive_along_the_row(issue_example):
    manifest = read_csv(issue_example / "b" / "manifest.csv")
    for orientation in paper.ORIENTATIONS:
        rows = [r for r in manifest if r["orientation"] == orientation]
        assert [int(r["sequence_index"]) for r in rows] == list(range(4))
        xy = np.array([[float(r["x"]), float(r["y"])] for r in rows])
        steps = np.linalg.norm(np.diff(xy, axis=0), axis=1)
        np.testing.assert_allclose(steps, WALKING_SPEED * paper.FRAME_STRIDE / paper.CAMERA_FPS, rtol=0.05)
        assert all(abs(float(r["lateral_offset"])) < 0.2 for r in rows)
        side = {"centre": 0.0, "left": -1.0, "right": 1.0}[orientation] * math.radians(23.5)
        assert all(abs(float(r["heading_error"]) - side) < math.radians(5) for r in rows)


def test_same_seed_same_bytes(tmp_path):
    config = SynthConfig(sites=["grugliasco", "z"], frames=2, seed=5, width=96, height=72)
    first = tree_digest(synth(tmp_path / "one", config))
    second = tree_digest(synth(tmp_path / "two", config))
    assert first == second
    other = tree_digest(
        synth(tmp_path / "three", SynthConfig(sites=["grugliasco", "z"], frames=2, seed=6, width=96, height=72))
    )
    assert other["z/images/z_centre_0000.jpg"] != first["z/images/z_centre_0000.jpg"]


def test_two_workers_write_the_same_files_as_one(tmp_path):
    config = SynthConfig(sites=["grugliasco", "z"], frames=2, seed=5, width=96, height=72, realism="field")
    one = tree_digest(synth(tmp_path / "one", config))
    two = tree_digest(synth(tmp_path / "two", dataclasses.replace(config, workers=2)))
    del one["synth.json"], two["synth.json"]  # it records the settings, workers among them
    assert one == two and len(one) > 3 * 2 * 2 * 3
    assert read_json(tmp_path / "two" / "synth.json")["workers"] == 2


def test_depth_png_holds_millimetres(tmp_path):
    out = synth(tmp_path / "s", SynthConfig(sites=["baone"], frames=1, width=64, height=48))
    depth = read_depth(out / "baone" / "depth" / "baone_centre_0000.png")
    assert depth.dtype == np.float32
    ground = depth[-1, 32]  # bottom centre: flat ground about h * fy / (v - cy) away
    fy = 24 / math.tan(math.radians(paper.CAMERA_VFOV_DEG) / 2)
    assert ground == pytest.approx(paper.CAMERA_HEIGHT_M * fy / 23.5, rel=0.1)


def test_refuses_non_empty_output_without_overwrite(tmp_path):
    out = tmp_path / "s"
    out.mkdir()
    (out / "keep.txt").write_text("user data")
    args = ["synth", str(out), "--sites", "q", "--frames", "1", "--size", "64x48"]
    result = runner.invoke(app, args)
    assert result.exit_code == 2
    assert "not empty" in result.output and "--overwrite" in result.output
    assert (out / "keep.txt").read_text() == "user data"
    result = runner.invoke(app, [*args, "--overwrite"])  # nor with it: synth did not write that folder
    assert result.exit_code == 2 and "vinetrain did not write" in result.output, result.output
    assert (out / "keep.txt").read_text() == "user data"
    (out / "keep.txt").unlink()
    assert runner.invoke(app, args).exit_code == 0
    (out / "stale.txt").write_text("left in synth's own folder")
    result = runner.invoke(app, [*args, "--overwrite"])
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in out.iterdir()) == [MARKER, "q", "synth.json"]
    assert sorted(image.filename for image in read_via(out / "q" / "via.json").images) == [
        f"q_{o}_0000.jpg" for o in sorted(paper.ORIENTATIONS)]
    assert read_rgb(out / "q" / "images" / "q_left_0000.jpg").shape == (48, 64, 3)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--frames", "0"], "frames = 0 is out of range (at least 1)"),
        (["--size", "64by48"], "WIDTHxHEIGHT"),
        (["--sites", "a,a"], "twice"),
        (["--sites", "../x"], "folder name"),
        (["--curve-radius", "3"], "too tight"),
    ],
)
def test_bad_options_fail_cleanly_and_write_nothing(tmp_path, args, message):
    out = tmp_path / "s"
    result = runner.invoke(app, ["synth", str(out), "--frames", "1", "--size", "64x48", *args])
    assert result.exit_code == 2, result.output
    assert message in result.output
    assert not out.exists()
    assert not list(tmp_path.iterdir())


def test_video_is_the_drive_at_30_fps(tmp_path):
    out = synth(tmp_path / "s", SynthConfig(sites=["baone"], frames=1, width=64, height=48, video=True))
    capture = cv2.VideoCapture(str(out / "baone" / "videos" / "baone_left.mp4"))
    assert capture.get(cv2.CAP_PROP_FPS) == pytest.approx(30)
    assert int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) == paper.FRAME_STRIDE
    ok, first = capture.read()
    capture.release()
    assert ok
    still = read_rgb(out / "baone" / "images" / "baone_left_0000.jpg")
    # Frame 0 of the video is image 0 of the drive (both lossy-compressed, so compare loosely).
    assert np.abs(cv2.cvtColor(first, cv2.COLOR_BGR2RGB).astype(int) - still.astype(int)).mean() < 12


def test_the_pergola_layout_covers_the_upper_band(tmp_path):
    """`synth --layout pergola`: the canopy closes over the corridor, so the true masks cover most of the upper
    band of every frame (in vsp rows the sky between the rows shows there), and the rough polygons follow."""
    out = tmp_path / "p"
    result = runner.invoke(app, ["synth", str(out), "--sites", "p", "--layout", "pergola", "--frames", "2",
                                 "--size", "160x120"])
    assert result.exit_code == 0, result.output
    assert read_json(out / "synth.json")["layout"] == "pergola"
    masks = [read_mask(path) for path in sorted((out / "p" / "masks").glob("*.png"))]
    assert len(masks) == 6
    for mask in masks:
        assert mask[: mask.shape[0] // 4].mean() > 0.8
    assert all(image.regions for image in read_via(out / "p" / "via.json").images)


def test_photo_drives_keep_to_a_line_beside_a_row_and_field_drives_to_the_middle():
    config = SynthConfig(sites=[f"walk-{index}" for index in range(6)], frames=2, realism="photo")
    shares = []
    for site in config.sites:
        world = site_world(site, config)
        to_face = (world.layout.spacing - world.appearance.canopy_thickness[1]) / 2
        for orientation in paper.ORIENTATIONS:
            drive = plan_drive(world, config, orientation)
            shares.append(drive.line / to_face)
            pose, offset, _ = drive.pose(world, 50)
            _, across = world.layout.to_rows(pose.x, pose.y)
            assert across - world.layout.corridor_midlines()[drive.corridor] == pytest.approx(offset, abs=1e-6)
            assert abs(offset - drive.line) <= config.lateral_amplitude + 1e-9
    assert max(abs(share) for share in shares) <= photo.WALKING_LINE
    assert min(shares) < -0.2 and max(shares) > 0.2  # both sides of the corridor, well off its middle
    field = dataclasses.replace(config, realism="field")
    assert all(plan_drive(site_world(site, field), field, "centre").line == 0.0 for site in field.sites)


def test_an_annotator_outline_bridges_narrow_gaps_and_keeps_a_small_margin():
    """At 200 px wide the closing kernel is 13 px (CLOSE_SHARE 0.06) and the margin kernel 5 px (GROW_SHARE
    0.025): a 6 px gap between two plants is bridged, a 40 px one is not, and the outline reaches 2 px past
    the canopy."""
    mask = np.zeros((120, 200), bool)
    mask[50:80, 20:60] = mask[50:80, 66:120] = mask[50:80, 160:190] = True
    covered = outline(mask)
    assert covered[mask].all() and covered[55:75, 60:66].all()  # the narrow gap, filled
    assert not covered[50:80, 130:150].any()  # the wide one, open
    assert covered[48, 30] and not covered[47, 30] and covered[65, 191] and not covered[65, 193]
