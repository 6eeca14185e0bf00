"""What the ROS 1 and ROS 2 integration tests share: a small ONNX model and frames to play, vinetrain installed in
a virtual environment of its own as a user installs it, and a run of tests/rosdrive.py (the stand-in camera and
robot, which starts the node) with its results."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from dsfixture import make_dataset, train_small

from vinetrain.control.run.pipeline import FramePipeline
from vinetrain.control.run.sequence import control
from vinetrain.control.settings import ControlSettings
from vinetrain.core.io import read_depth, read_mask, read_rgb, write_depth, write_rgb
from vinetrain.core.run import RunOptions
from vinetrain.dataset.layout import read_manifest
from vinetrain.export.exporter import ExportSettings, export
from vinetrain.runtime.predictor import load_model

ROOT = Path(__file__).resolve().parents[1]
DRIVE = Path(__file__).with_name("rosdrive.py")
FRAMES = 5
# Left out of the copy that is installed: what is not the project's source (and build/, whose stale files a build
# in place would put into the wheel).
NOT_SOURCE = shutil.ignore_patterns(".venv", ".git", "runs", "build", "dist", "*.egg-info", "__pycache__",
                                    ".*_cache", ".hypothesis")

_scenes: dict[str, Scene] = {}  # one per test session, for both ROS versions


@dataclass(frozen=True)
class Scene:
    model: Path
    played: Path  # rosdrive.py's frames: i.rgb (rgb8) and i.depth (16UC1 millimetres), meta.json
    images: Path  # the same frames as `vinetrain control` reads them
    depth: Path

    def expected(self, out: Path, settings: ControlSettings) -> list[dict[str, object]]:
        """`vinetrain control`'s commands on the frames."""
        return control(out, model=self.model, rgb=self.images, depth=self.depth, settings=settings,
                       run=RunOptions("cpu")).rows

    def masks(self, settings: ControlSettings) -> np.ndarray:
        """The thresholded masks of the frames, frame by frame, as the node publishes them (mono8, 0 or 255)."""
        pipeline = FramePipeline(load_model(self.model, "cpu"), settings.spc(), settings.on_fault,
                                 threshold=settings.threshold)
        return np.stack([pipeline.step(read_rgb(image), read_depth(self.depth / image.name))[1].astype(np.uint8) * 255
                         for image in sorted(self.images.glob("*.png"))])


def scene(tmp_path_factory) -> Scene:
    """A briefly trained network exported to ONNX, and test frames of its data set (green blobs) with the blobs
    near and the rest far in depth, so that the commands are not all faults."""
    if "scene" not in _scenes:
        root = tmp_path_factory.mktemp("rosscene")
        ds = make_dataset(root / "ds")
        model = export(train_small(ds, root / "run"), root / "model.onnx", settings=ExportSettings(frames=2)).path
        played = root / "played"
        samples = [s for s in read_manifest(ds) if s.split == "test"][:FRAMES]
        for i, sample in enumerate(samples):
            rgb = read_rgb(ds / sample.image)
            depth_mm = np.where(read_mask(ds / sample.mask), 1000, 4000).astype("<u2")
            write_rgb(played / "images" / f"{i:03d}.png", rgb)
            write_depth(played / "depth" / f"{i:03d}.png", depth_mm / 1000.0)
            (played / f"{i}.rgb").write_bytes(rgb.tobytes())
            (played / f"{i}.depth").write_bytes(depth_mm.tobytes())
        (played / "meta.json").write_text(json.dumps({"height": rgb.shape[0], "width": rgb.shape[1]}))
        _scenes["scene"] = Scene(model, played, played / "images", played / "depth")
    return _scenes["scene"]


def install_vinetrain(venv: Path, python: str, *, extra: str = "", system_site_packages: bool = False,
                      cache: Path) -> subprocess.CompletedProcess:
    """`pip install <project>[extra]` into a new virtual environment, as the README tells a user; the pip cache in
    `cache` (the test's temporary folder). The completed pip run: a non-zero returncode means it could not."""
    source = venv.parent / f"{venv.name}-source"
    shutil.copytree(ROOT, source, ignore=NOT_SOURCE)
    options = ["--system-site-packages"] if system_site_packages else []
    made = subprocess.run([python, "-m", "venv", *options, str(venv)], capture_output=True, text=True)
    if made.returncode != 0:
        return made
    requirement = f"{source}[{extra}]" if extra else str(source)
    return subprocess.run([str(venv / "bin" / "python"), "-m", "pip", "install", "-q", requirement],
                          capture_output=True, text=True, timeout=1200,
                          env={**os.environ, "PIP_CACHE_DIR": str(cache), "PIP_DISABLE_PIP_VERSION_CHECK": "1"})


@dataclass(frozen=True)
class Drive:
    """What tests/rosdrive.py saw: the last Twist after each frame, after the watchdog, before the node was
    signalled and at the end (and how long after the last frame that came); the last mask after each frame; the
    node's exit status and output."""

    after_frames: list[list[float]]
    after_watchdog: list[float]
    before_signal: list[float]
    final: list[float]
    final_after_s: float
    masks: np.ndarray | None
    returncode: int
    output: str


def drive(command: list[str], scene: Scene, out: Path, node: list[str], *, ros: int, stop: signal.Signals,
          resume: int, colour: str = "raw", depth: str = "16UC1", best_effort: bool = False, mask_topic: str = "",
          env: dict[str, str] | None = None) -> Drive:
    """Run rosdrive.py with `command` (the venv's python, under `unshare` for ROS 2) against the node started
    with `node`, and read what it saw."""
    options = [f"--ros={ros}", f"--frames={scene.played}", f"--out={out}", f"--stop={stop.name}",
               f"--colour={colour}", f"--depth={depth}", f"--mask-topic={mask_topic}", f"--resume={resume}"]
    if best_effort:
        options.append("--best-effort")
    run = subprocess.run([*command, str(DRIVE), *options, "--", *node], capture_output=True, text=True, timeout=300,
                         env=env)
    assert run.returncode == 0, f"rosdrive.py failed:\n{run.stdout[-3000:]}\n{run.stderr[-3000:]}"
    seen = json.loads((out / "seen.json").read_text())
    masks = np.load(out / "masks.npy") if (out / "masks.npy").exists() else None
    return Drive(seen["after_frames"], seen["after_watchdog"], seen["before_signal"], seen["final"],
                 seen["final_after_s"], masks, seen["returncode"], seen["output"])


def resume_frame(expected: list[dict[str, object]]) -> int:
    """The first frame with a real command (not a fault, v_x > 0): played again up to it, the robot drives when
    the node is signalled."""
    commands = [i for i, row in enumerate(expected) if int(row["fault"]) == 0 and float(row["v_x"]) > 0]
    assert commands, "every frame is a fault: the network did not learn the canopy"
    return commands[0]


def check_drive(seen: Drive, expected: list[dict[str, object]], watchdog: float, approx) -> None:  # noqa: ANN001
    """The node's Twists equal `vinetrain control`'s commands frame by frame; the watchdog and the signal stop
    the robot; the node ends cleanly (`approx`: pytest's)."""
    assert seen.returncode == 0 and "Traceback" not in seen.output, seen.output
    assert len(seen.after_frames) == FRAMES, seen.output
    for (v_x, w_z), row in zip(seen.after_frames, expected, strict=True):
        assert v_x == approx(float(row["v_x"]), abs=1e-5), seen.output
        assert w_z == approx(float(row["w_z"]), abs=1e-5), seen.output
    assert seen.after_watchdog == [0.0, 0.0]
    # The watchdog started the controller afresh: the same frames again give the same command.
    row = expected[resume_frame(expected)]
    assert seen.before_signal == [approx(float(row["v_x"]), abs=1e-5), approx(float(row["w_z"]), abs=1e-5)]
    # Signalled while the robot drives, the node's last word is: stand still; not the watchdog's, which would
    # come later.
    assert seen.final == [0.0, 0.0] and seen.final_after_s < watchdog, seen.output
