"""`vinetrain extract-frames BAG`: colour frames of a robot recording, each with its time-synchronised depth frame.

Reads ROS 1 bags (`.bag`, RealSense recordings included), and ROS 2 bags (a folder with metadata.yaml and .db3
or .mcap files), see bag_reader.py. Writes the layout of `vinetrain synth` for one site, the bag's stem
(core/site.py, data/README.md):

    OUT/images/<stem>_<colour frame number, 6 digits>.jpg   RGB
    OUT/depth/<same stem>.png                               uint16 millimetres, 0 = no data
    OUT/manifest.csv                                        file, site, orientation, sequence_index, stamp_ns,
                                                            depth_skew_ms

The frame number counts colour frames in header stamp order from 0, so a frame can be found again in its bag;
`sequence_index` counts the frames written (0, 1, 2, ...), as a drive of `synth` does.
"""

from __future__ import annotations

import contextlib
import tempfile
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from vinetrain.core.errors import VinetrainError, VinetrainWarning
from vinetrain.core.io import refuse_overlap, staged_dir, write_csv, write_depth, write_rgb
from vinetrain.core.progress import track
from vinetrain.core.run import RunOptions
from vinetrain.core.site import UNKNOWN_ORIENTATION, Site
from vinetrain.frames.bag_reader import BagReader, Topic, choose_topics, open_bag, refuse_unaligned
from vinetrain.frames.messages import decode_colour, decode_depth
from vinetrain.frames.pairing import Job, match, nearest_skew_ms, paired
from vinetrain.frames.settings import ExtractSettings

MANIFEST_COLUMNS = ("file", "site", "orientation", "sequence_index", "stamp_ns", "depth_skew_ms")


def is_bag(path: str | Path) -> bool:
    """A ROS 1 bag file (RealSense recordings included) or a ROS 2 bag folder."""
    path = Path(path)
    if path.is_dir():
        return (path / "metadata.yaml").is_file()
    return path.suffix.lower() == ".bag"


def bag_stem(bag: Path) -> str:
    # A ROS 2 bag is a folder: its whole name, which often carries a dotted date, is the recording's name.
    return bag.name if bag.is_dir() else bag.stem


def extract_bag(bag: str | Path, out: str | Path, settings: ExtractSettings | None = None,
                run: RunOptions | None = None) -> list[dict]:
    """Write one colour frame in the settings' `every` of `bag` with the depth frame nearest in time into `out`.

    Colour frames go in header stamp order; each is paired with the depth frame of the nearest header stamp, and
    skipped (counted in a warning) when that one is more than `max_skew_ms` away. Depth must be aligned to colour
    (same size). Returns the manifest rows, in sequence order.
    """
    settings, overwrite = settings or ExtractSettings(), (run or RunOptions()).overwrite
    bag, out = Path(bag), Path(out)
    _check_exists(bag)
    refuse_overlap(out, [bag])
    with open_bag(bag) as reader:
        colour, depth = choose_topics(reader, settings.rgb_topic, settings.depth_topic)
        jobs, skipped, total = _plan(reader, colour, depth, settings.every, settings.max_skew_ms)
        rows = _write(out, reader, colour, depth, jobs, settings.format, overwrite)
    _warn_skipped(bag, skipped, total, settings.max_skew_ms)
    return rows


def _warn_skipped(bag: Path, skipped: int, total: int, max_skew_ms: float) -> None:
    if skipped:
        warnings.warn(f"{bag}: {skipped} of {total} colour frame(s) skipped: no depth frame within {max_skew_ms:g} "
                      "ms of their stamp (--max-skew-ms)", VinetrainWarning, stacklevel=3)


def _check_exists(bag: Path) -> None:
    if not bag.exists():
        raise VinetrainError(f"{bag}: bag not found")


def _plan(reader: BagReader, colour: Topic, depth: Topic, every: int,
          max_skew_ms: float) -> tuple[list[Job], int, int]:
    """The frames to write, the number skipped for want of a depth frame near enough, and the colour frames
    considered."""
    stamps = reader.stamps([colour.name, depth.name])
    (colour_stamps, colour_received), (depth_stamps, depth_received) = stamps[colour.name], stamps[depth.name]
    if not (colour_stamps.all() and depth_stamps.all()):
        # A driver that leaves header stamps at zero: the recorder's receive times are the only clock left, and
        # both topics must then use it, or skews would compare two clocks.
        warnings.warn(f"{reader.bag}: some messages of {colour.name} or {depth.name} have no header stamp; pairing "
                      "them by the time they were recorded", VinetrainWarning, stacklevel=3)
        colour_stamps, depth_stamps = colour_received, depth_received
    jobs = match(colour_stamps, depth_stamps, every, round(max_skew_ms * 1e6))
    considered = len(range(0, len(colour_stamps), every))
    if not jobs:
        nearest = nearest_skew_ms(colour_stamps, depth_stamps)
        raise VinetrainError(f"{reader.bag}: no colour frame of {colour.name} has a depth frame of {depth.name} "
                             f"within {max_skew_ms:g} ms (the nearest is {nearest:.1f} ms away); raise --max-skew-ms")
    return jobs, considered - len(jobs), considered


def _decoded(reader: BagReader, colour: Topic, depth: Topic,
             jobs: list[Job]) -> Iterator[tuple[Job, str, np.ndarray, np.ndarray]]:
    """(job, frame name, RGB, depth in metres) of each planned frame, in the bag's order."""
    bag, stem, scale = reader.bag, bag_stem(reader.bag), reader.depth_scale(depth.name)
    stream = ((topic == colour.name, msg) for topic, _, msg in reader.messages([colour.name, depth.name]))
    pairs = paired(stream, jobs, lambda i, msg: decode_colour(msg, f"{bag}: {colour.name} message {i}"),
                   lambda i, msg: decode_depth(msg, scale, f"{bag}: {depth.name} message {i}"))
    for job, rgb, metres in pairs:
        if rgb.shape[:2] != metres.shape:
            refuse_unaligned(bag, colour, depth, metres.shape, rgb.shape[:2])
        yield job, f"{stem}_{job.frame:06d}", rgb, metres


def _write(out: Path, reader: BagReader, colour: Topic, depth: Topic, jobs: list[Job], image_format: str,
           overwrite: bool) -> list[dict]:
    bag, stem = reader.bag, bag_stem(reader.bag)
    sequence = {job.colour: i for i, job in enumerate(jobs)}
    rows: list[dict[str, Any]] = []
    with staged_dir(out, overwrite) as staging:
        site = Site(staging)
        for job, name, rgb, metres in track(_decoded(reader, colour, depth, jobs), f"frames of {bag.name}",
                                            len(jobs)):
            image = write_rgb(site.images / f"{name}.{image_format}", rgb)
            write_depth(site.depth_for(image.name), metres)
            rows.append({
                "file": image.name,
                "site": stem,
                "orientation": UNKNOWN_ORIENTATION,  # build-dataset reads it as unknown too
                "sequence_index": sequence[job.colour],
                "stamp_ns": job.stamp_ns,
                "depth_skew_ms": round(job.skew_ns / 1e6, 3),
            })
        _check_complete(bag, jobs, len(rows))
        rows.sort(key=lambda row: row["sequence_index"])
        write_csv(site.manifest, rows, MANIFEST_COLUMNS)
    return rows


def _check_complete(bag: Path, jobs: list[Job], read: int) -> None:
    if read != len(jobs):  # a message read in the first pass and not in the second: the file changed
        raise VinetrainError(f"{bag}: {len(jobs) - read} frame(s) vanished while reading; was the bag being "
                             "written?")


@contextlib.contextmanager
def bag_frames(bag: str | Path, max_skew_ms: float = 50,
               every: int = 1) -> Iterator[tuple[Iterator[tuple[str, np.ndarray, np.ndarray]], int]]:
    """The bag's frames decoded straight from its messages (one colour frame in `every` with its nearest depth
    frame, the default topics of `vinetrain extract-frames`): ((name, RGB, depth in metres) in stamp order, how
    many). Nothing is written, so the frames are exactly the bag's, with no JPEG round trip, for `control`."""
    bag = Path(bag)
    ExtractSettings(every=every, max_skew_ms=max_skew_ms)  # a reader, not a stage: the one place of these checks
    _check_exists(bag)
    with open_bag(bag) as reader:
        colour, depth = choose_topics(reader, None, None)
        jobs, skipped, total = _plan(reader, colour, depth, every, max_skew_ms)
        _warn_skipped(bag, skipped, total, max_skew_ms)

        def frames() -> Iterator[tuple[str, np.ndarray, np.ndarray]]:
            read = 0
            for _, name, rgb, metres in _decoded(reader, colour, depth, jobs):
                read += 1
                yield name, rgb, metres
            _check_complete(bag, jobs, read)

        yield frames(), len(jobs)


@contextlib.contextmanager
def extracted(bag: str | Path) -> Iterator[Site]:
    """The bag's frames extracted (every frame, the default topics) into a temporary site folder, for one run of
    a command that takes a site: `control`, `control-eval`."""
    with tempfile.TemporaryDirectory(prefix="vinetrain-bag-") as folder:
        site = Site(Path(folder) / bag_stem(Path(bag)))
        extract_bag(bag, site.root, ExtractSettings(every=1))
        yield site
