"""The shared plumbing: atomic writes, staged output folders, image/depth/mask files, config loading."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import pytest

from vinetrain.core.config import load_config
from vinetrain.core.errors import VinetrainError
from vinetrain.core.io import (
    MARKER,
    atomic_write_text,
    mark_output,
    read_depth,
    read_json,
    read_mask,
    read_rgb,
    staged_dir,
    write_depth,
    write_mask,
    write_rgb,
)


def test_atomic_write_leaves_no_temporary_files(tmp_path):
    target = tmp_path / "a" / "b.txt"
    atomic_write_text(target, "one")
    atomic_write_text(target, "two")
    assert target.read_text() == "two"
    assert [p.name for p in target.parent.iterdir()] == ["b.txt"]


def test_staged_dir_publishes_only_on_success(tmp_path):
    out = tmp_path / "out"
    with pytest.raises(RuntimeError), staged_dir(out) as stage:
        (stage / "half.txt").write_text("x")
        raise RuntimeError("boom")
    assert not out.exists() and not list(tmp_path.iterdir())
    with staged_dir(out) as stage:
        (stage / "done.txt").write_text("x")
    assert (out / "done.txt").read_text() == "x"
    assert [p.name for p in tmp_path.iterdir()] == ["out"]  # and no staging folder beside it


def test_staged_dir_refuses_then_replaces_with_overwrite(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "old.txt").write_text("old")
    mark_output(out)  # an earlier run's output
    with pytest.raises(VinetrainError, match="--overwrite"), staged_dir(out):
        pass
    with pytest.raises(RuntimeError), staged_dir(out, overwrite=True) as stage:
        (stage / "new.txt").write_text("new")
        raise RuntimeError("failed re-run")
    assert (out / "old.txt").read_text() == "old", "a failed re-run must keep the previous result"
    with staged_dir(out, overwrite=True) as stage:
        (stage / "new.txt").write_text("new")
    assert sorted(p.name for p in out.iterdir()) == [MARKER, "new.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_image_depth_mask_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (12, 16, 3), dtype=np.uint8)
    write_rgb(tmp_path / "x.png", rgb)
    np.testing.assert_array_equal(read_rgb(tmp_path / "x.png"), rgb)
    depth = np.array([[0.0, 1.2344, 9.9996], [65.0, 0.0006, 3.0]], np.float32)
    write_depth(tmp_path / "d.png", depth)
    np.testing.assert_allclose(read_depth(tmp_path / "d.png"), [[0.0, 1.234, 10.0], [65.0, 0.001, 3.0]], atol=1e-6)
    mask = rng.random((5, 7)) > 0.5
    write_mask(tmp_path / "m.png", mask)
    np.testing.assert_array_equal(read_mask(tmp_path / "m.png"), mask)


def test_unreadable_files_are_named(tmp_path):
    (tmp_path / "bad.jpg").write_bytes(b"not an image")
    with pytest.raises(VinetrainError, match="bad.jpg: not a readable image"):
        read_rgb(tmp_path / "bad.jpg")
    with pytest.raises(VinetrainError, match="missing.png: image not found"):
        read_rgb(tmp_path / "missing.png")
    (tmp_path / "bad.json").write_text("{oops")
    with pytest.raises(VinetrainError, match=r"bad.json: not valid JSON \(line 1"):
        read_json(tmp_path / "bad.json")


@dataclass(frozen=True)
class Job:
    epochs: int = 10
    lr: float = 1e-3
    device: Literal["auto", "cpu", "cuda"] = "auto"
    sites: list[str] = field(default_factory=lambda: ["a"])
    radius: float | None = None


def test_config_file_then_overrides(tmp_path):
    path = tmp_path / "job.yaml"
    path.write_text("epochs: 3\nlr: 1\nsites: [x, y]\n")
    job = load_config(Job, path, {"epochs": 5, "device": None})
    assert job == Job(epochs=5, lr=1.0, sites=["x", "y"])
    assert load_config(Job, None, {"radius": 20}).radius == 20.0


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("epochz: 3\n", "unknown key(s) epochz"),
        ("epochs: three\n", "epochs: expected an integer"),
        ("device: gpu\n", "device = 'gpu' is not one of auto, cpu, cuda"),
        ("- 1\n- 2\n", "must be a mapping"),
        ("epochs: [\n", "not valid YAML"),
    ],
)
def test_config_errors_name_file_and_key(tmp_path, text, message):
    path = tmp_path / "job.yaml"
    path.write_text(text)
    with pytest.raises(VinetrainError) as info:
        load_config(Job, path)
    assert message in str(info.value) and "job.yaml" in str(info.value)
