"""`vinetrain predict`: masks at each frame's size, overlays, the CSV, the video, sources and bad input."""

from __future__ import annotations

import contextlib
from pathlib import Path

import cv2
import numpy as np
import pytest
from onnx_models import conv_model
from test_bad_input import check_clean_failure
from typer.testing import CliRunner

from vinetrain import predict as predict_module
from vinetrain.cli import app
from vinetrain.core.io import read_csv, read_mask, read_rgb, write_rgb
from vinetrain.core.run import RunOptions
from vinetrain.predict import PredictSettings, predict

SHARED = Path(__file__).resolve().parents[2] / "shared" / "real-frames"
CPU = RunOptions("cpu")
SIZES = [(40, 60), (37, 53), (64, 48)]  # (height, width): frames of one folder need not share a size


def bright_frames(folder: Path, sizes=SIZES, seed: int = 0) -> list[np.ndarray]:
    """Frames with a bright vertical band (canopy for the conv model) on a dark, noisy ground."""
    rng = np.random.default_rng(seed)
    frames = []
    for i, (height, width) in enumerate(sizes):
        rgb = rng.integers(0, 60, (height, width, 3), dtype=np.uint8)
        left = width // 5 + 3 * i
        rgb[:, left : left + width // 4] = rng.integers(200, 256, (height, width // 4, 3), dtype=np.uint8)
        rgb[:, -width // 6 :] = 230
        write_rgb(folder / f"f{i:02d}.png", rgb)
        frames.append(rgb)
    return frames


def by_hand(rgb: np.ndarray, side: int, threshold: float) -> np.ndarray:
    """The conv model's mask at the frame's size, computed apart: 0.5 * (r + g + b) at the network's size, the
    sigmoid, bilinear back to the frame, then the threshold."""
    small = cv2.resize(rgb, (side, side), interpolation=cv2.INTER_AREA).astype(np.float64) / 255.0
    probability = 1.0 / (1.0 + np.exp(-0.5 * small.sum(axis=2)))
    back = cv2.resize(probability.astype(np.float32), rgb.shape[1::-1], interpolation=cv2.INTER_LINEAR)
    return back > threshold


@pytest.fixture
def model(tmp_path) -> Path:
    return conv_model(tmp_path / "m.onnx", (1, 3, 32, 32))


def test_masks_at_each_frame_size_overlays_csv_and_the_controllers_corridor(tmp_path, model):
    frames = bright_frames(tmp_path / "frames")
    args = ["predict", str(model), str(tmp_path / "frames"), "--out", str(tmp_path / "p"), "--threshold", "0.8",
            "--device", "cpu"]
    done = CliRunner().invoke(app, args)
    assert done.exit_code == 0, done.output
    assert "wrote 3 masks" in done.output
    rows = read_csv(tmp_path / "p" / "predict.csv")
    assert [row["frame"] for row in rows] == ["f00", "f01", "f02"]
    for i, (rgb, row) in enumerate(zip(frames, rows, strict=True)):
        mask = read_mask(tmp_path / "p" / "masks" / f"f{i:02d}.png")
        expected = by_hand(rgb, 32, 0.8)
        assert mask.shape == rgb.shape[:2] and (int(row["height"]), int(row["width"])) == rgb.shape[:2]
        assert (mask == expected).mean() > 0.998  # float32 rounding at the threshold only
        assert float(row["canopy_share"]) == pytest.approx(mask.mean(), abs=1e-4)
        assert read_rgb(tmp_path / "p" / "overlays" / f"f{i:02d}.jpg").shape == rgb.shape
    # The corridor is `control`'s, frame for frame, on the same model and threshold.
    control_csv = tmp_path / "c.csv"
    done = CliRunner().invoke(app, ["control", "--model", str(model), "--rgb", str(tmp_path / "frames"),
                                    "--out", str(control_csv), "--threshold", "0.8", "--device", "cpu"])
    assert done.exit_code == 0, done.output
    commands = read_csv(control_csv)
    assert [row["abscissa"] for row in rows] == [row["abscissa"] for row in commands]
    assert [row["fault"] for row in rows] == [row["fault"] for row in commands]
    assert any(row["abscissa"] for row in rows)
    for row in rows:
        if row["abscissa"]:  # column j of the 32-wide mask is centred at j: (j + 0.5) * W / 32 - 0.5
            expected_px = (float(row["abscissa"]) + 0.5) * int(row["width"]) / 32 - 0.5
            assert float(row["abscissa_px"]) == pytest.approx(expected_px, abs=0.06)
    # The settings are recorded and replayed with --config.
    replay = CliRunner().invoke(app, ["predict", str(model), str(tmp_path / "frames"), "--out", str(tmp_path / "r"),
                                      "--config", str(tmp_path / "p" / "predict.csv"), "--device", "cpu"])
    assert replay.exit_code == 0, replay.output
    assert (tmp_path / "r" / "predict.csv").read_text() == (tmp_path / "p" / "predict.csv").read_text()


def test_a_higher_threshold_keeps_fewer_pixels(tmp_path, model):
    bright_frames(tmp_path / "frames")
    shares = []
    for threshold in (0.7, 0.8):  # the conv model tops out at sigmoid(1.5) = 0.82
        result = predict(model, tmp_path / "frames", tmp_path / f"p{threshold}", PredictSettings(threshold=threshold),
                         CPU)
        shares.append(sum(float(row["canopy_share"]) for row in result.rows))
    assert shares[0] > shares[1] > 0


def test_a_video_source_every_nth_frame_and_the_overlay_video(tmp_path, model):
    frames = bright_frames(tmp_path / "frames", sizes=[(48, 64)] * 6)
    clip = tmp_path / "clip.mp4"
    writer = cv2.VideoWriter(str(clip), cv2.VideoWriter_fourcc(*"mp4v"), 20.0, (64, 48))
    for rgb in frames:
        writer.write(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    writer.release()
    out = tmp_path / "p"
    result = predict(model, clip, out, PredictSettings(every=2, threshold=0.8), CPU, video=out / "overlay.mp4")
    assert [row["frame"] for row in result.rows] == ["clip_000000", "clip_000002", "clip_000004"]
    assert sorted(p.name for p in (out / "masks").iterdir()) == [f"clip_00000{i}.png" for i in (0, 2, 4)]
    capture = cv2.VideoCapture(str(out / "overlay.mp4"))
    count = 0
    while capture.read()[0]:
        count += 1
    assert count == 3 and capture.get(cv2.CAP_PROP_FPS) == pytest.approx(10.0)  # the clip's 20 / every 2
    capture.release()


def test_a_bag_gives_its_depth_to_the_controller(tmp_path, model, monkeypatch):
    frames = bright_frames(tmp_path / "frames", sizes=[(48, 64)] * 3)
    seen = []

    @contextlib.contextmanager
    def fake_bag(bag, every=1):
        yield ((f"bag_{i:06d}", rgb, np.full(rgb.shape[:2], 2.0, np.float32)) for i, rgb in enumerate(frames)), 3

    def control(self, mask, depth):
        seen.append(depth)
        return original(self, mask, depth)

    original = predict_module.FramePipeline.control
    monkeypatch.setattr(predict_module, "is_bag", lambda path: True)
    monkeypatch.setattr(predict_module, "bag_frames", fake_bag)
    monkeypatch.setattr(predict_module.FramePipeline, "control", control)
    (tmp_path / "row.bag").write_bytes(b"")
    result = predict(model, tmp_path / "row.bag", tmp_path / "p", run=CPU)
    assert [row["frame"] for row in result.rows] == ["bag_000000", "bag_000001", "bag_000002"]
    assert len(seen) == 3 and all(depth is not None and depth.shape == (32, 32) for depth in seen)


@pytest.mark.skipif(not SHARED.is_dir(), reason="needs ../shared/real-frames")
def test_the_shared_real_frames_one_mask_per_frame_at_its_size(tmp_path, model):
    result = predict(model, SHARED / "images", tmp_path / "p", PredictSettings(threshold=0.8), CPU)
    images = sorted((SHARED / "images").glob("*.png"))
    assert [row["frame"] for row in result.rows] == [path.stem for path in images]
    for path in images:
        assert read_mask(tmp_path / "p" / "masks" / f"{path.stem}.png").shape == read_rgb(path).shape[:2]


def test_bad_input_one_error_line_nothing_written(tmp_path, model):
    bright_frames(tmp_path / "frames")
    (tmp_path / "one.png").write_bytes((tmp_path / "frames" / "f00.png").read_bytes())
    (tmp_path / "empty").mkdir()
    (tmp_path / "twice").mkdir()
    for suffix in (".png", ".jpg"):
        write_rgb(tmp_path / "twice" / f"a{suffix}", np.zeros((8, 8, 3), np.uint8))
    frames, out = str(tmp_path / "frames"), tmp_path / "out"
    for args, message in [
        ([str(model), str(tmp_path / "nope"), "--out", str(out)], "not found"),
        ([str(model), str(tmp_path / "one.png"), "--out", str(out)], "one image"),
        ([str(model), str(tmp_path / "empty"), "--out", str(out)], "no image files"),
        ([str(model), str(tmp_path / "twice"), "--out", str(out)], "several images named a"),
        ([str(model), frames, "--out", str(out), "--every", "0"], "every"),
        ([str(model), frames, "--out", str(out), "--threshold", "1.5"], "threshold"),
        ([str(model), frames, "--out", str(out), "--video", str(tmp_path / "v.gif")], ".mp4"),
        ([str(tmp_path / "m.pt"), frames, "--out", str(out)], "m.pt"),
    ]:
        line = check_clean_failure(["predict", *args, "--device", "cpu"], out)
        assert message in line, (args, line)
    inside = tmp_path / "frames" / "in"
    assert "inside the input" in check_clean_failure(["predict", str(model), frames, "--out", str(inside)], inside)
    (tmp_path / "taken").mkdir()
    (tmp_path / "taken" / "x.txt").write_text("mine")
    done = CliRunner().invoke(app, ["predict", str(model), frames, "--out", str(tmp_path / "taken")])
    assert done.exit_code == 2 and "--overwrite" in done.output
    assert [p.name for p in (tmp_path / "taken").iterdir()] == ["x.txt"]
