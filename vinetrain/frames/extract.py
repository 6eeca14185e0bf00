"""`vinetrain extract-frames`: frames of videos, or of one bag (colour with aligned depth, a site's layout)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from vinetrain.core.errors import VinetrainError
from vinetrain.core.io import check_outputs
from vinetrain.core.run import RunOptions
from vinetrain.frames.bags import extract_bag, is_bag
from vinetrain.frames.settings import ExtractSettings
from vinetrain.frames.video import extract_frames


@dataclass(frozen=True)
class Extracted:
    frames: int  # colour frames written
    bag: Path | None  # the bag they came from, with their depth; None: from videos


def extract(inputs: Sequence[str | Path], out: str | Path, settings: ExtractSettings | None = None,
            run: RunOptions | None = None) -> Extracted:
    """Videos -> one frame in `every` of each (vinetrain.frames.video); one bag -> its colour frames with the
    nearest depth frames and a manifest (vinetrain.frames.bags). A bag is read alone, and topics are a bag's."""
    settings, run = settings or ExtractSettings(), run or RunOptions()
    paths = [Path(path) for path in inputs]
    check_outputs({"--out": out}, paths, run.overwrite, folders=("--out",))
    bags = [path for path in paths if is_bag(path)]
    if bags:
        if len(paths) > 1:
            raise VinetrainError(f"{bags[0]}: a bag is read alone, one per call ({len(paths)} inputs given); run "
                                 "extract-frames once per bag, each with its own --out")
        return Extracted(len(extract_bag(bags[0], out, settings, run)), bags[0])
    given = [flag for flag, value in (("--rgb-topic", settings.rgb_topic), ("--depth-topic", settings.depth_topic))
             if value is not None]
    if given:
        raise VinetrainError(f"{' and '.join(given)}: only a bag has topics, and no input is a bag (a .bag file or a "
                             "folder with metadata.yaml)")
    return Extracted(len(extract_frames(paths, out, settings, run)), None)
