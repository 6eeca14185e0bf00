"""Videos: `read_video`, their frames as RGB; `vinetrain extract-frames`, one frame in `every` of each video written
out, as the paper did (one in 25 at 30 FPS).

Frames are written as OUT/<video stem>_<frame index, 6 digits>.<format>, the index counting from 0 in the
video, so a frame can always be found again in its source.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from pathlib import Path

import cv2
import numpy as np

from vinetrain.core.errors import VinetrainError
from vinetrain.core.io import refuse_overlap, staged_dir, write_rgb
from vinetrain.core.progress import track
from vinetrain.core.run import RunOptions
from vinetrain.frames.settings import ExtractSettings


def frame_stem(video: Path, index: int) -> str:
    return f"{video.stem}_{index:06d}"


def _open(video: Path) -> cv2.VideoCapture:
    capture = cv2.VideoCapture(str(video))
    if not capture.isOpened():
        raise VinetrainError(f"{video}: OpenCV cannot open this video (unknown format or damaged file)")
    return capture


def read_video(video: Path, every: int = 1) -> Iterator[tuple[int, np.ndarray]]:
    """(index, RGB) of frames 0, every, 2 * every, ... of `video`, the index counting every frame from 0."""
    capture = _open(video)
    try:
        index = 0
        # grab() decodes nothing, so the skipped frames cost little; retrieve() decodes the kept ones.
        while capture.grab():
            if index % every == 0:
                ok, bgr = capture.retrieve()
                if not ok:
                    raise VinetrainError(f"{video}: frame {index} cannot be decoded")
                yield index, cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
            index += 1
    finally:
        capture.release()
    if index == 0:
        raise VinetrainError(f"{video}: the video has no frames OpenCV can read")


def kept_count(video: Path, every: int) -> int | None:
    """How many frames `read_video` yields, as the container tells it (None where it does not), for a progress
    bar: some containers only estimate their length, so nothing else may rely on it."""
    capture = _open(video)
    try:
        count = int(capture.get(cv2.CAP_PROP_FRAME_COUNT))
    finally:
        capture.release()
    return -(-count // every) if count > 0 else None


def extract_frames(videos: Sequence[str | Path], out: str | Path, settings: ExtractSettings | None = None,
                   run: RunOptions | None = None) -> list[Path]:
    """Write frames 0, every, 2 * every, ... of each video into `out`; returns the written paths."""
    settings, overwrite = settings or ExtractSettings(), (run or RunOptions()).overwrite
    every, image_format = settings.every, settings.format
    files = [Path(v) for v in videos]
    if not files:
        raise VinetrainError("no video given")
    stems: dict[str, Path] = {}
    for video in files:
        if video.is_dir():
            raise VinetrainError(f"{video}: a folder, not a video; give its video files (e.g. {video}/*.mp4), or a "
                                 "ROS 2 bag folder (one with metadata.yaml)")
        if not video.is_file():
            raise VinetrainError(f"{video}: video not found")
        if video.stem in stems:
            raise VinetrainError(f"{video} and {stems[video.stem]} have the same name; frame names would collide")
        stems[video.stem] = video
    out = Path(out)
    refuse_overlap(out, files)
    written: list[Path] = []
    with staged_dir(out, overwrite) as staging:
        for video in files:
            frames = track(read_video(video, every), f"frames of {video.name}", kept_count(video, every))
            for index, rgb in frames:
                name = f"{frame_stem(video, index)}.{image_format}"
                write_rgb(staging / name, rgb)
                written.append(out / name)
    return written
