"""Figures and videos, written the way every other output is: complete or not at all.

A matplotlib figure is rendered into memory and renamed into place; a video is encoded into a temporary file
beside its destination and renamed when the last frame is in, so an interrupted run leaves no half file.
"""

from __future__ import annotations

import io
import os
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from vinetrain.core.errors import VinetrainError
from vinetrain.core.io import atomic_write_bytes, require_suffix

VIDEO_SUFFIXES = (".mp4",)  # mp4v is the one encoder every OpenCV wheel carries


def pyplot():  # noqa: ANN201 (the matplotlib.pyplot module)
    """matplotlib.pyplot on the Agg backend: figures here only ever go to files, and an interactive backend
    would need a display (none on a server or in CI)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def check_figure_path(flag: str, path: str | Path | None) -> None:
    """Before the work a figure comes after: a PNG name, and matplotlib there to draw it (a runtime install
    lacks it; the CLI names the extra)."""
    if path is None:
        return
    require_suffix(flag, Path(path), ".png")
    pyplot()


def write_figure(path: str | Path, figure, dpi: int = 100) -> Path:  # noqa: ANN001 (a matplotlib Figure)
    """Save `figure` as PNG at `path` atomically and close it."""
    plt = pyplot()
    buffer = io.BytesIO()
    try:
        figure.savefig(buffer, format="png", dpi=dpi)
    finally:
        plt.close(figure)
    return atomic_write_bytes(path, buffer.getvalue())


def check_video_path(path: str | Path) -> Path:
    """Refuse a video name OpenCV would silently write nothing to (e.g. `.gif`, or no suffix)."""
    path = Path(path)
    if path.suffix.lower() not in VIDEO_SUFFIXES:
        raise VinetrainError(f"{path}: videos are written as MP4; name the file with a .mp4 suffix")
    return path


def write_video(path: str | Path, frames: Iterable[np.ndarray], fps: float) -> Path:
    """Encode RGB uint8 frames (all of one size) as an MP4 at `path`, atomically; returns the path."""
    import cv2

    path = check_video_path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_name(f".{path.stem}.partial-{os.getpid()}{path.suffix}")
    writer = None
    try:
        for rgb in frames:
            if writer is None:
                size = rgb.shape[:2]
                writer = cv2.VideoWriter(str(temporary), cv2.VideoWriter.fourcc(*"mp4v"), fps, size[::-1])
                if not writer.isOpened():
                    raise VinetrainError(f"{path}: OpenCV cannot write MP4 video on this machine (no mp4v encoder)")
            if rgb.shape[:2] != size:  # OpenCV would drop the frame without a word
                raise VinetrainError(f"{path}: a frame of {rgb.shape[1]} x {rgb.shape[0]} in a video of "
                                     f"{size[1]} x {size[0]}")
            writer.write(cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR))
        if writer is None:
            raise VinetrainError(f"{path}: no frames to write")
        writer.release()
        writer = None
        os.replace(temporary, path)
    finally:
        if writer is not None:
            writer.release()
        temporary.unlink(missing_ok=True)
    return path
