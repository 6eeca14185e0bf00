"""Data safety: output permissions, staging left by killed runs, inputs that would silently give wrong masks or a
useless training run."""

from __future__ import annotations

import errno
import os
import subprocess
import sys
import textwrap
import warnings
from pathlib import Path

import cv2
import numpy as np
import pytest
from dsfixture import make_dataset, untrained_checkpoint
from test_bad_input import check_clean_failure
from typer.testing import CliRunner
from via_files import via2_json

from vinetrain.annotations.annotate import annotate_refine
from vinetrain.annotations.settings import AnnotateSettings
from vinetrain.cli import app
from vinetrain.core.errors import VinetrainError, VinetrainWarning
from vinetrain.core.io import read_csv, staged_dir, write_json, write_mask, write_rgb
from vinetrain.core.run import RunOptions
from vinetrain.dataset.build import DatasetSettings, build_dataset

ROOT = Path(__file__).resolve().parents[1]


def run_python(code: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=60)


# --- 1. files and folders get the user's umask, not tempfile's private modes -------------------------------


def test_written_files_and_staged_folders_follow_the_umask(tmp_path):
    # In a fresh process: the umask is read once, when vinetrain.core.io is imported.
    result = run_python("""
        import importlib, os, stat
        for umask in (0o022, 0o077):
            os.umask(umask)
            import vinetrain.core.io as vio
            vio = importlib.reload(vio)
            vio.atomic_write_text(f"file_{umask:o}.txt", "x")
            with vio.staged_dir(f"out_{umask:o}") as stage:
                vio.atomic_write_text(stage / "inside.txt", "x")
            modes = [os.stat(p).st_mode & 0o777 for p in (f"file_{umask:o}.txt", f"out_{umask:o}",
                                                           f"out_{umask:o}/inside.txt")]
            print(" ".join(f"{m:o}" for m in modes))
    """, tmp_path)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split("\n")[:2] == ["644 755 644", "600 700 600"]


# --- 2. staging folders: removed on SIGTERM / SIGINT, and after SIGKILL by the next run into the same place --


def test_sigterm_and_sigint_inside_staged_dir_remove_the_staging_folder(tmp_path):
    # The child starts with Ctrl-C's usual handling whatever this run inherited: under `nohup` or
    # `(trap '' INT; make test)` SIGINT arrives ignored, and staged_dir rightly leaves an ignored signal ignored.
    result = run_python("""
        import os, signal, time
        signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        from vinetrain.core.io import staged_dir
        try:
            with staged_dir("out") as stage:
                (stage / "half.txt").write_text("x")
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(10)
        except KeyboardInterrupt:
            print("interrupted", sorted(os.listdir(".")), signal.getsignal(signal.SIGTERM) == signal.SIG_DFL)
        with staged_dir("out") as stage:
            (stage / "half.txt").write_text("x")
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(10)
        print("not reached")
    """, tmp_path)
    assert result.stdout.strip() == "interrupted [] True", result.stderr
    assert result.returncode == 128 + 15, result.stderr
    assert sorted(os.listdir(tmp_path)) == []


def test_a_signal_the_process_ignores_stays_ignored_inside_staged_dir(tmp_path):
    # A background job's SIGINT: the block runs on, publishes its folder, and the signal is still ignored after.
    result = run_python("""
        import os, signal
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        from vinetrain.core.io import staged_dir
        with staged_dir("out") as stage:
            os.kill(os.getpid(), signal.SIGINT)
            (stage / "done.txt").write_text("x")
        print(sorted(os.listdir(".")), sorted(os.listdir("out")), signal.getsignal(signal.SIGINT) == signal.SIG_IGN)
    """, tmp_path)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "['out'] ['.vinetrain', 'done.txt'] True"


def dead_pid() -> int:
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


def test_staging_of_killed_runs_is_removed_by_the_next_run_and_that_of_live_runs_kept(tmp_path):
    dead = dead_pid()
    stale = [tmp_path / f".out.partial-{dead}-abc", tmp_path / f".out.old-{dead}-1f2e"]
    kept = [tmp_path / f".out.partial-{os.getpid()}-xyz",  # a run still going
            tmp_path / ".out.partial-legacy",  # no process id: its owner cannot be told
            tmp_path / f".other.partial-{dead}-abc"]  # another output's
    for folder in stale + kept:
        folder.mkdir()
        (folder / "half.png").write_bytes(b"x")
    with staged_dir(tmp_path / "out") as stage:
        (stage / "done.txt").write_text("x")
    assert (tmp_path / "out" / "done.txt").is_file()
    assert not any(folder.exists() for folder in stale)
    assert all((folder / "half.png").is_file() for folder in kept)


# --- 3, 4, 5. annotate-refine: grayscale images, regions outside their image, seeding ----------------------


def test_refinement_refuses_grayscale_images_8_and_16_bit(tmp_path):
    ramp = np.tile(np.linspace(0, 1, 40), (30, 1))
    (tmp_path / "img").mkdir()
    cv2.imwrite(str(tmp_path / "img" / "gray8.png"), (ramp * 255).astype(np.uint8))
    cv2.imwrite(str(tmp_path / "img" / "gray16.png"), (ramp * 65535).astype(np.uint16))
    rect = [(("rect", 5, 5, 20, 15), {})]
    for name in ("gray8.png", "gray16.png"):
        write_json(tmp_path / f"{name}.json", via2_json({name: rect}))
        out = tmp_path / f"out_{name}"
        with pytest.raises(VinetrainError, match=rf"{name}: grayscale image .*excess green.*--no-refine"):
            annotate_refine(tmp_path / f"{name}.json", tmp_path / "img", out)
        assert not out.exists() and not list(tmp_path.glob(f".{out.name}.partial-*"))
        (row,) = annotate_refine(tmp_path / f"{name}.json", tmp_path / "img", out, AnnotateSettings(refine=False))
        assert row["rough_px"] == row["refined_px"] == 300


def test_region_wholly_outside_its_image_is_an_error_partly_outside_a_warning(tmp_path):
    write_rgb(tmp_path / "img" / "a.png", np.zeros((30, 40, 3), np.uint8))
    write_json(tmp_path / "v.json", via2_json({"a.png": [(("rect", 2, 2, 5, 5), {}),
                                                         (("rect", 100, 80, 20, 10), {})]}))
    with pytest.raises(VinetrainError, match=r"v.json: image 'a.png', region 1: lies wholly outside the image, "
                                             r"which is 40x30 \(the region spans x 100 to 120, y 80 to 90\); "
                                             r"were the frames annotated at another size\?"):
        annotate_refine(tmp_path / "v.json", tmp_path / "img", tmp_path / "out", AnnotateSettings(refine=False))
    assert not (tmp_path / "out").exists()
    write_json(tmp_path / "v.json", via2_json({"a.png": [(("rect", 30, -5, 20, 10), {})]}))
    with pytest.warns(VinetrainWarning, match=r"region\(s\) 0 reach outside the image and were clipped"):
        (row,) = annotate_refine(tmp_path / "v.json", tmp_path / "img", tmp_path / "out",
                                 AnnotateSettings(refine=False))
    assert row["rough_px"] == 10 * 5


def leafy_frame(rng: np.random.Generator) -> np.ndarray:
    """Sky, soil and noisy leaves: a mixture fitted on a few hundred sampled pixels depends on which ones."""
    image = np.zeros((60, 80, 3))
    image[:30], image[30:] = (170, 200, 235), (140, 110, 80)
    leaves = rng.random((60, 80)) < 0.5
    image[leaves] = (60, 125, 40)
    image += rng.normal(0, 25, image.shape)
    return np.clip(image, 0, 255).astype(np.uint8)


def test_refinement_is_seeded_by_the_image_name_not_its_place_in_the_project(tmp_path):
    rng = np.random.default_rng(1)
    for name in ("a.png", "b.png", "new.png"):
        write_rgb(tmp_path / "img" / name, leafy_frame(rng))
    band = [(("rect", 4, 4, 72, 52), {})]
    write_json(tmp_path / "one.json", via2_json({"a.png": band, "b.png": band}))
    write_json(tmp_path / "two.json", via2_json({"new.png": band, "b.png": band, "a.png": band}))
    fast = AnnotateSettings(components=4, sample=200)
    one = annotate_refine(tmp_path / "one.json", tmp_path / "img", tmp_path / "one", fast)
    annotate_refine(tmp_path / "two.json", tmp_path / "img", tmp_path / "two", fast)
    assert all(0 < row["refined_px"] < row["rough_px"] for row in one)
    for name in ("a.png", "b.png"):
        assert (tmp_path / "one" / name).read_bytes() == (tmp_path / "two" / name).read_bytes(), name


# --- 6. build-dataset: a validation share that rounds to no image ------------------------------------------


def test_validation_share_rounding_to_no_image_warns_with_the_count(tmp_path):
    site = tmp_path / "site"
    for i in range(5):
        write_rgb(site / "images" / f"f{i}.png", np.full((16, 16, 3), 40 * i, np.uint8))
        write_mask(site / "masks" / f"f{i}.png", np.eye(16, dtype=bool))
    with pytest.warns(VinetrainWarning, match=r"--val 0.1 of 5 sample\(s\) rounds to 0 validation images; "
                                              r"training needs at least one: use --val 0.2 or more"):
        samples = build_dataset([site], tmp_path / "ds", DatasetSettings(size=8, val=0.1))
    assert [s.split for s in samples].count("val") == 0
    with warnings.catch_warnings():
        warnings.simplefilter("error", VinetrainWarning)
        samples = build_dataset([site], tmp_path / "ds2", DatasetSettings(size=8, val=0.2))
    assert [s.split for s in samples].count("val") == 1


# --- 7. training refuses a split whose masks are all empty -------------------------------------------------


@pytest.mark.parametrize("split", ["train", "val"])
def test_training_refuses_a_split_without_canopy(tmp_path, split):
    from vinetrain.train.config import TrainConfig
    from vinetrain.train.loop import train

    ds = make_dataset(tmp_path / "ds", per_split={"train": 4, "val": 2}, size=32)
    for row in read_csv(ds / "manifest.csv"):
        if row["split"] == split:
            write_mask(ds / row["mask"], np.zeros((32, 32), bool))
    out = tmp_path / "run"
    with pytest.raises(VinetrainError, match=rf"ds: no mask of the '{split}' split has canopy .*exported empty"):
        train(ds, out, TrainConfig(pretrained="none", epochs=1, batch_size=4), RunOptions("cpu"))
    assert not out.exists()


# --- 8. a full disk (issue 32, item 6): one `error:` line naming the file, no traceback, nothing half-written -


class _FullDisk:
    """What a write to a full disk raises: an OSError with no file name."""

    def __init__(self, fd: int, mode: str) -> None:
        os.close(fd)

    def __enter__(self) -> _FullDisk:
        return self

    def __exit__(self, *exc: object) -> None:
        pass

    def write(self, data: bytes) -> int:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def test_a_full_disk_is_one_error_line(tmp_path, monkeypatch):
    ds = make_dataset(tmp_path / "ds", per_split={"train": 2, "val": 1}, size=32)
    checkpoint = untrained_checkpoint(tmp_path / "m.pt", size=32)
    monkeypatch.setattr(os, "fdopen", _FullDisk)
    for args, out in [
        (["synth", tmp_path / "s", "--sites", "q", "--frames", "1", "--size", "64x48"], tmp_path / "s"),
        (["pre-annotate", checkpoint, "--images", ds / "images", "--out", tmp_path / "p.json", "--device", "cpu"],
         tmp_path / "p.json"),
        (["export", checkpoint, "-o", tmp_path / "m.onnx"], tmp_path / "m.onnx"),
    ]:
        result = CliRunner().invoke(app, [str(a) for a in args])
        line = check_clean_failure(args, out, result=result)
        assert os.strerror(errno.ENOSPC) in line, line
    result = CliRunner().invoke(app, [str(a) for a in ["train", "--data", ds, "--out", tmp_path / "run",
                                                       "--pretrained", "none", "--epochs", "1", "--device", "cpu"]])
    assert result.exit_code == 2 and "Traceback" not in result.output, result.output
    assert result.output.startswith("error: ") and os.strerror(errno.ENOSPC) in result.output, result.output


# --- 9. annotate-refine --label: images left without a region (issue 32, item 7) ----------------------------


def test_images_whose_regions_all_fail_the_label_filter_are_named(tmp_path):
    """`--label source=person` on a pre-annotated project: the frames nobody corrected keep only source=model
    regions, and their all-black masks would teach "no canopy"; each is named in a warning."""
    for name in ("a.png", "b.png", "c.png"):
        write_rgb(tmp_path / "img" / name, np.zeros((30, 40, 3), np.uint8))
    write_json(tmp_path / "v.json", via2_json({
        "a.png": [(("rect", 2, 2, 10, 10), {"source": "person"})],
        "b.png": [(("rect", 2, 2, 10, 10), {"source": "model"})],
        "c.png": [(("rect", 2, 2, 10, 10), {"source": "model"}), (("rect", 20, 2, 5, 5), {"source": "model"})],
    }))
    with pytest.warns(VinetrainWarning, match=r"v.json: 2 image\(s\) have regions but none matching source=person, "
                                              r"so their masks are written with no canopy at all: 'b.png', 'c.png'"):
        rows = annotate_refine(tmp_path / "v.json", tmp_path / "img", tmp_path / "out",
                               AnnotateSettings(refine=False, labels=["source=person"]))
    assert [(r["image"], r["regions"], r["rough_px"]) for r in rows] == [("a.png", 1, 100), ("b.png", 0, 0),
                                                                          ("c.png", 0, 0)]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # every image keeps a region: nothing to say
        annotate_refine(tmp_path / "v.json", tmp_path / "img", tmp_path / "out2", AnnotateSettings(refine=False))


# --- 10. annotate-refine keeps pre-annotate's polygons as drawn (issue 32, item 8) --------------------------


def test_refinement_keeps_model_drawn_regions_as_drawn(tmp_path):
    """A region the model drew (source=model) outlines its pixel mask already; refinement by colour would drop
    its shaded leaves. A region drawn by a person is rough and is refined."""
    rng = np.random.default_rng(0)
    image = leafy_frame(rng)
    image[40:, :40] = image[40:, :40] // 3  # shaded leaves and soil
    write_rgb(tmp_path / "img" / "a.png", image)
    for source, refined_whole in (("model", True), ("person", False)):
        write_json(tmp_path / f"{source}.json", via2_json({"a.png": [(("rect", 0, 20, 80, 40), {"source": source})]}))
        (row,) = annotate_refine(tmp_path / f"{source}.json", tmp_path / "img", tmp_path / source,
                                 AnnotateSettings(sample=2000))
        assert row["rough_px"] == 80 * 40
        assert (row["refined_px"] == row["rough_px"]) == refined_whole, (source, row)
