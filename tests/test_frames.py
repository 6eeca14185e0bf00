"""extract-frames: one frame in N, names carrying the video stem and frame index, bad input."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from vinetrain.cli import app
from vinetrain.core.errors import VinetrainError, VinetrainWarning
from vinetrain.core.io import MARKER, read_rgb
from vinetrain.core.run import RunOptions
from vinetrain.frames.settings import ExtractSettings
from vinetrain.frames.video import extract_frames, kept_count, read_video


def write_video(path, frames=60, size=(32, 24)):
    """Frame i is a flat grey of level 4 * i, so a frame tells its index."""
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30, size)
    assert writer.isOpened()
    for i in range(frames):
        writer.write(np.full((size[1], size[0], 3), 4 * i, np.uint8))
    writer.release()
    return path


def test_keeps_one_frame_in_every_and_names_it_after_video_and_index(tmp_path):
    videos = [write_video(tmp_path / "row_a.avi"), write_video(tmp_path / "row_b.avi", frames=30)]
    written = extract_frames(videos, tmp_path / "frames", ExtractSettings(every=25))
    names = [p.name for p in written]
    assert names == ["row_a_000000.jpg", "row_a_000025.jpg", "row_a_000050.jpg",
                     "row_b_000000.jpg", "row_b_000025.jpg"]
    assert sorted(p.name for p in (tmp_path / "frames").iterdir()) == [MARKER, *names]
    for path in written:
        index = int(path.stem.rsplit("_", 1)[1])
        assert abs(float(read_rgb(path).mean()) - 4 * index) < 6  # the frame of that index, not a neighbour


def test_png_and_every_frame(tmp_path):
    written = extract_frames([write_video(tmp_path / "v.avi", frames=5)], tmp_path / "f",
                             ExtractSettings(every=1, format="png"))
    assert [p.name for p in written] == [f"v_{i:06d}.png" for i in range(5)]
    assert read_rgb(written[0]).shape == (24, 32, 3)


def test_read_video_gives_rgb_frames_with_their_index_in_the_video(tmp_path):
    video = write_video(tmp_path / "v.avi", frames=12)
    frames = list(read_video(video, every=5))
    assert [index for index, _ in frames] == [0, 5, 10] and kept_count(video, 5) == 3
    for index, rgb in frames:
        assert rgb.shape == (24, 32, 3) and abs(float(rgb.mean()) - 4 * index) < 6
    assert [index for index, _ in read_video(video)] == list(range(12))
    (tmp_path / "junk.avi").write_bytes(b"\x00" * 100)
    with pytest.raises(VinetrainError, match="junk.avi: OpenCV cannot open this video|junk.avi: the video has no"):
        list(read_video(tmp_path / "junk.avi"))


def test_control_runs_on_a_video_naming_frames_as_extract_frames_does(tmp_path, monkeypatch):
    from test_control import GreenPredictor

    from vinetrain.control.run import sequence

    video = write_video(tmp_path / "row.avi", frames=3)
    monkeypatch.setattr(sequence, "load_model", lambda *_: GreenPredictor())
    with pytest.warns(VinetrainWarning, match="no --depth"):
        rows = sequence.control(tmp_path / "c.csv", model="green", rgb=video).rows
    assert [r["frame"] for r in rows] == ["row_000000", "row_000001", "row_000002"]


def test_cli(tmp_path):
    video = write_video(tmp_path / "v.avi")
    result = CliRunner().invoke(app, ["extract-frames", str(video), "--out", str(tmp_path / "f"), "--every", "30"])
    assert result.exit_code == 0, result.output
    assert "wrote 2 frames from 1 video(s)" in result.output
    result = CliRunner().invoke(app, ["extract-frames", str(video), "--out", str(tmp_path / "f")])
    assert result.exit_code == 2 and "--overwrite" in result.output


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda d: [d / "missing.mp4"], "missing.mp4: video not found"),
        (lambda d: [d / "junk.mp4"], "junk.mp4: OpenCV cannot open this video|junk.mp4: the video has no frames"),
        (lambda d: [write_video(d / "a.avi"), write_video(d / "sub" / "a.avi")], "have the same name"),
        (lambda d: [], "no video given"),
    ],
)
def test_bad_videos_are_refused_and_nothing_written(tmp_path, make, message):
    (tmp_path / "sub").mkdir()
    (tmp_path / "junk.mp4").write_bytes(b"\x00" * 100)
    with pytest.raises(VinetrainError, match=message):
        extract_frames(make(tmp_path), tmp_path / "out")
    assert not (tmp_path / "out").exists()
    assert not list(tmp_path.glob(".out.partial-*"))


def test_bad_options_are_refused(tmp_path):
    video = write_video(tmp_path / "v.avi", frames=2)
    with pytest.raises(VinetrainError, match=r"every = 0 is out of range \(at least 1\)"):
        extract_frames([video], tmp_path / "out", ExtractSettings(every=0))
    with pytest.raises(VinetrainError, match="format = 'gif' is not one of jpg, png"):
        extract_frames([video], tmp_path / "out", ExtractSettings(format="gif"))  # type: ignore[arg-type]
    with pytest.raises(VinetrainError, match="contains the input"):
        extract_frames([video], tmp_path, run=RunOptions(overwrite=True))
