"""`vinetrain control`: the per-frame pipeline over a recorded sequence, one command per frame, as CSV.

    frame,abscissa,v_x_raw,w_z_raw,v_x,w_z,fault

`raw` values are the control law's, before the EMA; on a fault the abscissa and raw values are empty and
`fault` is 1. Frames are taken in name order (images in a folder) or in order (a video); depth frames, when
given, pair with the colour frames by position and must be as many and of the same size.
"""

from __future__ import annotations

import contextlib
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vinetrain.control.pipeline import FramePipeline
from vinetrain.control.spc import Command, FaultPolicy, SPCConfig
from vinetrain.core.errors import VinetrainError, VinetrainWarning
from vinetrain.core.io import list_images, read_depth, read_mask, read_rgb, refuse_overlap, write_csv
from vinetrain.core.progress import track
from vinetrain.frames.bags import extracted, is_bag
from vinetrain.frames.video import frame_stem, read_video
from vinetrain.runtime.predictor import load_model

COLUMNS = ("frame", "abscissa", "v_x_raw", "w_z_raw", "v_x", "w_z", "fault")
VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv", ".webm")


@dataclass(frozen=True)
class Frame:
    name: str
    rgb: np.ndarray | None  # None when masks are given instead
    mask: np.ndarray | None
    depth: np.ndarray | None


def command_row(name: str, command: Command) -> dict[str, object]:
    def number(value: float | None) -> str:
        return "" if value is None else f"{value:.6f}"

    return {"frame": name, "abscissa": "" if command.abscissa is None else f"{command.abscissa:.2f}",
            "v_x_raw": number(command.v_x_raw), "w_z_raw": number(command.w_z_raw), "v_x": number(command.v_x),
            "w_z": number(command.w_z), "fault": int(command.fault)}


def _listed(folder: Path, what: str) -> list[Path]:
    if not folder.is_dir():
        raise VinetrainError(f"{folder}: {what} folder not found")
    files = list_images(folder)
    if not files:
        raise VinetrainError(f"{folder}: no image files in this {what} folder")
    return files


def frames(rgb: Path | None, depth: Path | None, masks: Path | None) -> tuple[Iterator[Frame], int | None]:
    """The sequence's frames (lazily) and how many there are (None for a video, known only at its end)."""
    depth_files = _listed(depth, "depth") if depth is not None else None
    if masks is not None:
        mask_files = _listed(masks, "masks")
        _same_length(mask_files, depth_files, masks, depth)

        def read_given(i: int, path: Path) -> Frame:
            mask = read_mask(path)
            return Frame(path.stem, None, mask, _depth(depth_files, i, mask.shape))

        return (read_given(i, p) for i, p in enumerate(mask_files)), len(mask_files)
    if rgb is None:
        raise VinetrainError("control: give --rgb (a folder of frames or a video) or --masks")
    if rgb.is_file() and rgb.suffix.lower() in VIDEO_SUFFIXES:
        if depth_files is not None:
            raise VinetrainError(f"{rgb}: a video has no depth frames to pair by name; extract its frames first "
                                 "(`vinetrain extract-frames --every 1`) to use --depth")
        return (Frame(frame_stem(rgb, i), image, None, None) for i, image in read_video(rgb)), None
    rgb_files = _listed(rgb, "RGB")
    _same_length(rgb_files, depth_files, rgb, depth)

    def read(i: int, path: Path) -> Frame:
        image = read_rgb(path)
        return Frame(path.stem, image, None, _depth(depth_files, i, image.shape[:2]))

    return (read(i, p) for i, p in enumerate(rgb_files)), len(rgb_files)


def _same_length(files: list[Path], depth_files: list[Path] | None, folder: Path, depth: Path | None) -> None:
    if depth_files is not None and len(depth_files) != len(files):
        raise VinetrainError(f"{folder} has {len(files)} frames but {depth} has {len(depth_files)} depth frames: "
                             "each colour frame needs its aligned depth frame")


def _depth(depth_files: list[Path] | None, index: int, shape: tuple[int, int]) -> np.ndarray | None:
    if depth_files is None:
        return None
    depth = read_depth(depth_files[index])
    if depth.shape != shape:
        raise VinetrainError(f"{depth_files[index]}: depth is {depth.shape[1]}x{depth.shape[0]} but its frame is "
                             f"{shape[1]}x{shape[0]}: the depth must be aligned to the colour stream")
    return depth


def control(out: str | Path, model: str | Path | None = None, masks: str | Path | None = None,
            rgb: str | Path | None = None, depth: str | Path | None = None, on_fault: FaultPolicy = "stop",
            config: SPCConfig = SPCConfig(), device: str = "auto") -> list[dict[str, object]]:
    """Commands for every frame of a sequence, written to the CSV `out`; returns the rows."""
    if (model is None) == (masks is None):
        raise VinetrainError("control: give either --model (run the network on --rgb) or --masks (given masks)")
    out = Path(out)
    inputs = [Path(p) for p in (model, masks, rgb, depth) if p is not None]
    refuse_overlap(out, inputs, replaces_out=False)
    if out.suffix.lower() != ".csv":
        raise VinetrainError(f"--out {out}: the commands file must be a .csv")
    predictor = load_model(model, device) if model is not None else None
    with from_bag(rgb, depth) as (rgb, depth):
        sequence, total = frames(Path(rgb) if rgb else None, Path(depth) if depth else None,
                                 Path(masks) if masks else None)
        if depth is None:
            warnings.warn("no --depth: the depth cut is skipped, so canopy of far rows counts as obstacle",
                          VinetrainWarning, stacklevel=2)
        pipeline = FramePipeline(predictor, config, on_fault)
        rows = []
        for frame in track(sequence, "controlling", total=total):
            if frame.mask is not None:
                command, _ = pipeline.step_mask(frame.mask, frame.depth)
            else:
                command, _ = pipeline.step(frame.rgb, frame.depth)
            rows.append(command_row(frame.name, command))
    write_csv(out, rows, COLUMNS)
    return rows


@contextlib.contextmanager
def from_bag(rgb: str | Path | None, depth: str | Path | None) -> Iterator[tuple[Path | None, Path | None]]:
    """A recording given as --rgb (a ROS 1/2 or RealSense bag): its colour and aligned depth frames, extracted
    into a temporary folder for the run (every frame; the default topics of `vinetrain extract-frames`)."""
    if rgb is None or not is_bag(rgb):
        yield (Path(rgb) if rgb is not None else None), (Path(depth) if depth is not None else None)
        return
    if depth is not None:
        raise VinetrainError(f"--rgb {rgb} is a bag, which holds its own depth: leave out --depth")
    with extracted(rgb) as site:
        yield site.images, site.depth
