"""`vinetrain control`: the per-frame pipeline over a recorded sequence, one command per frame, as CSV.

    frame,abscissa,v_x_raw,w_z_raw,v_x,w_z,fault

`raw` values are the control law's, before the EMA; on a fault the abscissa and raw values are empty and
`fault` is 1. The first line, `# settings: {...}`, holds the settings as JSON (the threshold the masks were cut
at included): saved as a file, `--config` takes them back, so a drive is replayed exactly.

Frames are taken in name order (images in a folder) or in order (a video); depth frames, when given, pair with
the colour frames (or masks) by name and must be of the same size (`vinetrain.control.run.inputs`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import time
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vinetrain.control.run.inputs import (
    check_camera_frame,
    listed,
    paired_depth,
    read_single_channel_mask,
    warn_no_depth,
)
from vinetrain.control.run.loop_times import LoopTimes
from vinetrain.control.run.pipeline import FramePipeline, PreparedFrame
from vinetrain.control.settings import ControlSettings
from vinetrain.control.spc import Command
from vinetrain.core.config import record_comment
from vinetrain.core.errors import VinetrainError, VinetrainWarning
from vinetrain.core.io import IMAGE_SUFFIXES, check_outputs, read_depth, read_rgb, require_suffix, write_csv, write_json
from vinetrain.core.progress import track
from vinetrain.core.read_ahead import DEFAULT_READ_AHEAD, check_read_ahead
from vinetrain.core.read_ahead import read_ahead as read_ahead_of
from vinetrain.core.run import RunOptions
from vinetrain.frames.bags import bag_frames, is_bag
from vinetrain.frames.video import frame_stem, read_video
from vinetrain.runtime.predictor import ModelSpec, load_model

COLUMNS = ("frame", "abscissa", "v_x_raw", "w_z_raw", "v_x", "w_z", "fault")
VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv", ".webm")


@dataclass(frozen=True)
class Frame:
    name: str
    rgb: np.ndarray | None  # None when masks are given instead
    mask: np.ndarray | None
    depth: np.ndarray | None


def command_row(name: str, command: Command) -> dict[str, Any]:
    def number(value: float | None) -> str:
        return "" if value is None else f"{value:.6f}"

    return {"frame": name, "abscissa": "" if command.abscissa is None else f"{command.abscissa:.2f}",
            "v_x_raw": number(command.v_x_raw), "w_z_raw": number(command.w_z_raw), "v_x": number(command.v_x),
            "w_z": number(command.w_z), "fault": int(command.fault)}


def frames(rgb: Path | None, depth: Path | None, masks: Path | None) -> tuple[Iterator[Frame], int | None]:
    """The sequence's frames (lazily) and how many there are (None for a video, known only at its end)."""
    if masks is not None:
        mask_files = listed(masks, "--masks", "masks")
        depth_files = _paired(mask_files, depth)

        def read_given(i: int, path: Path) -> Frame:
            mask = read_single_channel_mask(path)
            return Frame(path.stem, None, mask, _depth(depth_files, i, mask.shape))

        return (read_given(i, p) for i, p in enumerate(mask_files)), len(mask_files)
    if rgb is None:
        raise VinetrainError("control: give --rgb (a folder of frames or a video) or --masks")
    if rgb.is_file():
        if rgb.suffix.lower() not in VIDEO_SUFFIXES:
            one = "one image" if rgb.suffix.lower() in IMAGE_SUFFIXES else "not a video"
            raise VinetrainError(f"--rgb {rgb}: {one}; --rgb takes a folder of frames, a video "
                                 f"({', '.join(VIDEO_SUFFIXES)}) or a bag (a single frame goes in a folder of its own)")
        if depth is not None:
            raise VinetrainError(f"{rgb}: a video has no depth frames to pair by name; extract its frames first "
                                 "(`vinetrain extract-frames --every 1`) to use --depth")
        return (Frame(frame_stem(rgb, i), image, None, None) for i, image in read_video(rgb)), None
    rgb_files = listed(rgb, "--rgb", "RGB frames")
    depth_files = _paired(rgb_files, depth)

    def read(i: int, path: Path) -> Frame:
        image = read_rgb(path)
        return Frame(path.stem, image, None, _depth(depth_files, i, image.shape[:2]))

    return (read(i, p) for i, p in enumerate(rgb_files)), len(rgb_files)


def _paired(files: list[Path], depth: Path | None) -> list[Path] | None:
    return paired_depth(files, depth, "--depth") if depth is not None else None


def _depth(depth_files: list[Path] | None, index: int, shape: tuple[int, int]) -> np.ndarray | None:
    if depth_files is None:
        return None
    depth = read_depth(depth_files[index])
    if depth.shape != shape:
        raise VinetrainError(f"{depth_files[index]}: depth is {depth.shape[1]}x{depth.shape[0]} but its frame is "
                             f"{shape[1]}x{shape[0]}: the depth must be aligned to the colour stream")
    return depth


@dataclass(frozen=True)
class ControlRun:
    rows: list[dict[str, Any]]  # one per frame, the CSV's columns
    timing: dict  # LoopTimes.summary: frames/s and each stage's share of the frame time

    @property
    def faults(self) -> int:
        return sum(int(row["fault"]) for row in self.rows)


def control(out: str | Path, model: str | Path | None = None, masks: str | Path | None = None,
            rgb: str | Path | None = None, depth: str | Path | None = None, settings: ControlSettings | None = None,
            run: RunOptions | None = None, *, json_path: str | Path | None = None,
            read_ahead: int = DEFAULT_READ_AHEAD) -> ControlRun:
    """Commands for every frame of a sequence, written to the CSV `out` (after a first line `# settings: JSON`,
    the settings used), and where the time went to `json_path` (LoopTimes.summary). The sequence is `rgb` run
    through the network `model`, or the given `masks` (so `out` comes first: the inputs are alternatives).

    Frames are decoded and prepared by a thread `read_ahead` frames ahead of the network (0: in the loop)."""
    settings, run = settings or ControlSettings(), run or RunOptions()
    if (model is None) == (masks is None):
        raise VinetrainError("control: give either --model (run the network on --rgb) or --masks (given masks)")
    check_read_ahead(read_ahead)
    out = Path(out)
    if out.suffix.lower() != ".csv":
        raise VinetrainError(f"--out {out}: the commands file must be a .csv")
    if json_path is not None:
        require_suffix("--json", Path(json_path), ".json")
    check_outputs({"--out": out, "--json": json_path}, [model, masks, rgb, depth], run.overwrite)
    if masks is not None:
        settings = _without_network(settings)
    with recording(rgb, depth, masks) as (sequence, total, has_depth):
        predictor = None if model is None else \
            load_model(ModelSpec(Path(model), run.device, settings.runtime, settings.threads))
        if not has_depth:
            warn_no_depth("no --depth")
        pipeline = FramePipeline(predictor, settings.spc(), settings.on_fault, threshold=settings.threshold)
        rows, times = _run(pipeline, sequence, total, read_ahead)
    write_csv(out, rows, COLUMNS, comment=record_comment(settings.record(pipeline.threshold)))
    done = ControlRun(rows, times.summary(read_ahead))
    if json_path is not None:
        write_json(json_path, {**done.timing, "faults": done.faults})
    return done


NETWORK_SETTINGS = ("runtime", "threads", "threshold")


def _without_network(settings: ControlSettings) -> ControlSettings:
    """Given masks run no network, so its settings are not used: the CSV records their defaults, not what it
    did not use."""
    defaults = ControlSettings()
    given = [name for name in NETWORK_SETTINGS if getattr(settings, name) != getattr(defaults, name)]
    if given:
        warnings.warn(f"--masks: no network runs, so {', '.join(given)} go unused (the CSV records the defaults)",
                      VinetrainWarning, stacklevel=3)
    return dataclasses.replace(settings, **{name: getattr(defaults, name) for name in NETWORK_SETTINGS})


def _run(pipeline: FramePipeline, sequence: Iterator[Frame], total: int | None,
         read_ahead: int) -> tuple[list[dict[str, Any]], LoopTimes]:
    times = LoopTimes()

    def prepared() -> Iterator[tuple[str, PreparedFrame]]:
        while True:
            with times.stage("read"):
                frame = next(sequence, None)
            if frame is None:
                return
            with times.stage("prepare"):
                ready = pipeline.prepare(frame.rgb, frame.depth, frame.mask)
            yield frame.name, ready

    frames = read_ahead_of(prepared(), read_ahead) if read_ahead else prepared()
    rows = []
    start = waited_from = time.perf_counter()
    for name, frame in track(frames, "controlling", total=total):
        times.add("wait", time.perf_counter() - waited_from)
        with times.stage("network"):
            mask = pipeline.segment_prepared(frame)
        with times.stage("controller"):
            command = pipeline.control(mask, frame.depth)
        with times.stage("record"):
            rows.append(command_row(name, command))
        times.frames += 1
        waited_from = time.perf_counter()
    times.wall_seconds = time.perf_counter() - start
    return rows, times


@contextlib.contextmanager
def recording(rgb: str | Path | None, depth: str | Path | None,
              masks: str | Path | None) -> Iterator[tuple[Iterator[Frame], int | None, bool]]:
    """The frames of the sequence (lazily), how many (None for a video) and whether they have depth. A bag given
    as --rgb (ROS 1/2, RealSense) is decoded straight from its messages: colour and aligned depth, no files."""
    if rgb is not None and is_bag(rgb):
        if depth is not None:
            raise VinetrainError(f"--rgb {rgb} is a bag, which holds its own depth: leave out --depth")
        with bag_frames(rgb) as (stream, total):
            yield _first_checked(Frame(name, image, None, metres) for name, image, metres in stream), total, True
        return
    # The frames' errors come here, before the model loads.
    sequence, count = frames(Path(rgb) if rgb else None, Path(depth) if depth else None,
                             Path(masks) if masks else None)
    yield _first_checked(sequence), count, depth is not None


def _first_checked(sequence: Iterator[Frame]) -> Iterator[Frame]:
    for index, frame in enumerate(sequence):
        if index == 0 and frame.rgb is not None:
            check_camera_frame(frame.name, frame.rgb)
        yield frame
