"""`vinetrain extract-frames`: keep one frame in `every` of each video, as the paper did (one in 25 at 30 FPS).

Frames are written as OUT/<video stem>_<frame index, 6 digits>.<format>, the index counting from 0 in the
video, so a frame can always be found again in its source.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2

from vinetrain import paper
from vinetrain.errors import VinetrainError
from vinetrain.io import refuse_overlap, staged_dir, write_rgb
from vinetrain.progress import track

FORMATS = ("jpg", "png")


def frame_name(video: Path, index: int, image_format: str) -> str:
    return f"{video.stem}_{index:06d}.{image_format}"


def extract_frames(
    videos: Sequence[str | Path],
    out: str | Path,
    every: int = paper.FRAME_STRIDE,
    image_format: str = "jpg",
    overwrite: bool = False,
) -> list[Path]:
    """Write frames 0, every, 2 * every, ... of each video into `out`; returns the written paths."""
    videos = [Path(v) for v in videos]
    if not videos:
        raise VinetrainError("no video given")
    if every < 1:
        raise VinetrainError(f"--every must be at least 1, got {every}")
    if image_format not in FORMATS:
        raise VinetrainError(f"--format must be one of {', '.join(FORMATS)}, got {image_format!r}")
    stems: dict[str, Path] = {}
    for video in videos:
        if not video.is_file():
            raise VinetrainError(f"{video}: video not found")
        if video.stem in stems:
            raise VinetrainError(f"{video} and {stems[video.stem]} have the same name; frame names would collide")
        stems[video.stem] = video
    out = Path(out)
    refuse_overlap(out, videos)
    written: list[Path] = []
    with staged_dir(out, overwrite) as staging:
        for video in videos:
            names = [frame_name(video, i, image_format) for i in _extract(video, staging, every, image_format)]
            written.extend(out / name for name in names)
    return written


def _extract(video: Path, staging: Path, every: int, image_format: str) -> list[int]:
    capture = cv2.VideoCapture(str(video))
    if not capture.isOpened():
        raise VinetrainError(f"{video}: OpenCV cannot open this video (unknown format or damaged file)")
    try:
        count = int(capture.get(cv2.CAP_PROP_FRAME_COUNT))
        total = -(-count // every) if count > 0 else None
        return list(track(_kept(capture, video, staging, every, image_format), f"frames of {video.name}", total))
    finally:
        capture.release()


def _kept(capture: cv2.VideoCapture, video: Path, staging: Path, every: int, image_format: str):
    index = 0
    # grab() decodes nothing, so the skipped frames cost little; retrieve() decodes the kept ones.
    while capture.grab():
        if index % every == 0:
            ok, bgr = capture.retrieve()
            if not ok:
                raise VinetrainError(f"{video}: frame {index} cannot be decoded")
            write_rgb(staging / frame_name(video, index, image_format), cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
            yield index
        index += 1
    if index == 0:
        raise VinetrainError(f"{video}: the video has no frames OpenCV can read")
