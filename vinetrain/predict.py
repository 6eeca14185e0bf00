"""`vinetrain predict`: what a network makes of real footage, frame by frame, as files to look at.

    OUT/masks/<frame>.png      0/255 canopy mask at the frame's own size (the probabilities resized, then cut)
    OUT/overlays/<frame>.jpg   the frame with the canopy tinted and the controller's corridor drawn (none: fault)
    OUT/predict.csv            frame, width, height, canopy_share, abscissa, abscissa_px, fault
    --video X.mp4              the overlays as a video

The corridor is the controller's, as `control` runs it (the network's mask at its input size, the temporal
fusion, the depth cut where the source has depth, SPC): `abscissa` in the columns of that mask, as `control`
writes it, `abscissa_px` in the frame's pixels. A source is a folder of images (name order), a video or a bag
(colour with its aligned depth). The CSV's first line records the settings, so `--config predict.csv` replays them.
"""

from __future__ import annotations

import contextlib
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from vinetrain.control.run.inputs import listed, warn_no_depth
from vinetrain.control.run.pipeline import FramePipeline
from vinetrain.control.settings import SPCSettings
from vinetrain.control.spc import Command
from vinetrain.core.config import at_least, record_comment, setting
from vinetrain.core.errors import VinetrainError
from vinetrain.core.figures import check_video_path, write_video
from vinetrain.core.io import IMAGE_SUFFIXES, check_outputs, read_rgb, staged_dir, write_csv, write_mask, write_rgb
from vinetrain.core.overlay import paint
from vinetrain.core.progress import track
from vinetrain.core.run import RunOptions
from vinetrain.frames.bags import bag_frames, is_bag
from vinetrain.frames.video import frame_stem, kept_count, read_video
from vinetrain.runtime.postprocess import full_size_mask
from vinetrain.runtime.predictor import ModelSpec, load_model

COLUMNS = ("frame", "width", "height", "canopy_share", "abscissa", "abscissa_px", "fault")
VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv", ".webm")
CANOPY_TINT = (0, 200, 0)
CORRIDOR_COLOUR = (255, 220, 0)
FAULT_COLOUR = (230, 0, 0)
FOLDER_FPS = 10.0  # a folder or a bag says nothing of its frame rate


@dataclass(frozen=True)
class PredictSettings(SPCSettings):
    every: int = setting(1, "Take one frame in this many (the first, then every N-th) of the source.")
    fps: float | None = setting(None, f"Frame rate of --video (unset: the source video's divided by --every; "
                                f"{FOLDER_FPS:g} for a folder or a bag).")

    def __post_init__(self) -> None:
        super().__post_init__()
        at_least("predict settings", "every", self.every, 1)
        if self.fps is not None and not self.fps > 0:
            raise VinetrainError(f"predict settings: fps must be above 0, got {self.fps}")


@dataclass(frozen=True)
class Prediction:
    rows: list[dict[str, Any]]  # one per frame, the CSV's columns
    out: Path
    video: Path | None


@dataclass(frozen=True)
class Source:
    frames: Iterator[tuple[str, np.ndarray, np.ndarray | None]]  # (name, RGB, depth in metres or None), lazily
    total: int | None  # how many (None: not known before the end)
    rate: float | None  # frames per second of the source itself (None: not known)
    has_depth: bool


@contextlib.contextmanager
def source_frames(source: Path, every: int) -> Iterator[Source]:
    """One frame in `every` of a folder of images, a video or a bag."""
    if is_bag(source):
        with bag_frames(source, every=every) as (stream, total):
            yield Source(stream, total, None, True)
        return
    if source.is_file():
        if source.suffix.lower() not in VIDEO_SUFFIXES:
            one = "one image (put it in a folder of its own)" if source.suffix.lower() in IMAGE_SUFFIXES else \
                "neither a video nor a bag"
            raise VinetrainError(f"{source}: {one}; SOURCE is a folder of images, a video "
                                 f"({', '.join(VIDEO_SUFFIXES)}) or a ROS 1/2 or RealSense bag")
        capture = cv2.VideoCapture(str(source))
        rate = capture.get(cv2.CAP_PROP_FPS) if capture.isOpened() else 0.0
        capture.release()
        frames = ((frame_stem(source, i), rgb, None) for i, rgb in read_video(source, every))
        yield Source(frames, kept_count(source, every), rate if rate > 0 else None, False)
        return
    files = listed(source, "SOURCE", "images")[::every]
    twice = sorted(stem for stem, count in Counter(p.stem for p in files).items() if count > 1)
    if twice:
        raise VinetrainError(f"{source}: several images named {twice[0]} (e.g. a .jpg and a .png); the masks are "
                             "named after the frames, so stems must be unique")
    yield Source(((path.stem, read_rgb(path), None) for path in files), len(files), None, False)


def overlay(rgb: np.ndarray, mask: np.ndarray, abscissa_px: float | None) -> np.ndarray:
    """The frame with the canopy tinted and the corridor's vertical line, or a red FAULT where there is none."""
    shown = paint(rgb, [(mask, CANOPY_TINT)], 0.45)
    height, width = mask.shape
    thickness = max(1, round(width / 200))
    if abscissa_px is None:
        cv2.putText(shown, "FAULT", (thickness * 4, height // 8 + 8), cv2.FONT_HERSHEY_SIMPLEX,
                    max(0.4, width / 640), FAULT_COLOUR, thickness, cv2.LINE_AA)
    else:
        x = round(abscissa_px)
        cv2.line(shown, (x, 0), (x, height - 1), CORRIDOR_COLOUR, thickness)
    return shown


def frame_abscissa(command: Command, mask_width: int, frame_width: int) -> float | None:
    """The corridor's abscissa in the frame's pixels: column j of the mask is centred at j (control.spc), so
    its centre maps to (j + 0.5) * frame_width / mask_width - 0.5."""
    if command.abscissa is None:
        return None
    return (command.abscissa + 0.5) * frame_width / mask_width - 0.5


def predict(model: str | Path, source: str | Path, out: str | Path, settings: PredictSettings = PredictSettings(),
            run: RunOptions | None = None, *, video: str | Path | None = None) -> Prediction:
    """Masks, overlays and predict.csv of `model` on every `settings.every`-th frame of `source`, in the folder
    `out` (written complete or not at all), and the overlays as the MP4 `video` if given (inside `out` or not)."""
    run = run or RunOptions()
    overwrite = run.overwrite
    source, out = Path(source), Path(out)
    video = check_video_path(video) if video is not None else None
    if not source.exists():
        raise VinetrainError(f"SOURCE {source}: not found")
    inside = video is not None and out.resolve() in video.resolve().parents
    check_outputs({"--out": out, **({} if inside else {"--video": video})}, [model, source], overwrite,
                  folders=("--out",))
    with source_frames(source, settings.every) as frames, staged_dir(out, overwrite) as staging:
        predictor = load_model(ModelSpec(Path(model), run.device, settings.runtime, settings.threads))
        if not frames.has_depth:
            warn_no_depth(f"{source} has no depth")
        pipeline = FramePipeline(predictor, settings.spc(), "stop", threshold=settings.threshold)
        rows: list[dict[str, Any]] = []
        shown = _run(pipeline, track(frames.frames, "predicting", total=frames.total), staging, rows)
        target = staging / video.resolve().relative_to(out.resolve()) if inside and video is not None else video
        if target is not None:
            fps = settings.fps or (frames.rate / settings.every if frames.rate else FOLDER_FPS)
            write_video(target, _one_size(shown), fps)
        else:
            for _ in shown:  # the work is in the generator
                pass
        write_csv(staging / "predict.csv", rows, COLUMNS, comment=record_comment(settings.record(pipeline.threshold)))
    return Prediction(rows, out, video)


def _run(pipeline: FramePipeline, frames: Iterator[tuple[str, np.ndarray, np.ndarray | None]], staging: Path,
         rows: list[dict[str, Any]]) -> Iterator[np.ndarray]:
    """Each frame's mask and overlay written and its row appended to `rows`; yields the overlays, in order."""
    predictor, threshold = pipeline.predictor, pipeline.threshold
    assert predictor is not None and threshold is not None  # predict's pipeline runs a network
    for name, rgb, depth in frames:
        prepared = pipeline.prepare(rgb, depth)
        probabilities = predictor.predict(prepared.batch)[0, 0]
        command = pipeline.control(probabilities > threshold, prepared.depth)
        mask = full_size_mask(probabilities, rgb.shape[:2], threshold)
        abscissa_px = frame_abscissa(command, probabilities.shape[1], rgb.shape[1])
        write_mask(staging / "masks" / f"{name}.png", mask)
        shown = overlay(rgb, mask, abscissa_px)
        write_rgb(staging / "overlays" / f"{name}.jpg", shown)
        rows.append({"frame": name, "width": rgb.shape[1], "height": rgb.shape[0],
                     "canopy_share": f"{mask.mean():.4f}",
                     "abscissa": "" if command.abscissa is None else f"{command.abscissa:.2f}",
                     "abscissa_px": "" if abscissa_px is None else f"{abscissa_px:.1f}",
                     "fault": int(command.fault)})
        yield shown


def _one_size(frames: Iterator[np.ndarray]) -> Iterator[np.ndarray]:
    """The frames at the first one's size: a video has one size, a folder's images need not."""
    size = None
    for frame in frames:
        size = size or frame.shape[:2]
        yield frame if frame.shape[:2] == size else cv2.resize(frame, size[::-1], interpolation=cv2.INTER_AREA)
