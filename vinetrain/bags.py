"""`vinetrain extract-frames BAG`: colour frames of a robot recording, each with its time-synchronised depth frame.

Reads ROS 1 bags (`.bag`, RealSense recordings included), and ROS 2 bags (a folder with metadata.yaml and .db3
or .mcap files) with the pure-Python `rosbags` package, an optional dependency imported only here, when a bag is
read. Writes the layout of `vinetrain synth` for one site, the bag's stem (data/README.md):

    OUT/images/<stem>_<colour frame number, 6 digits>.jpg   RGB
    OUT/depth/<same stem>.png                               uint16 millimetres, 0 = no data
    OUT/manifest.csv                                        file, site, orientation, sequence_index, stamp_ns,
                                                            depth_skew_ms

The frame number counts colour frames in header stamp order from 0, so a frame can be found again in its bag;
`sequence_index` counts the frames written (0, 1, 2, ...), as a drive of `synth` does.
"""

from __future__ import annotations

import contextlib
import fnmatch
import math
import struct
import tempfile
import warnings
from collections import Counter, defaultdict
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

import cv2
import numpy as np

from vinetrain.errors import VinetrainError, VinetrainWarning
from vinetrain.io import refuse_overlap, staged_dir, write_csv, write_depth, write_rgb
from vinetrain.progress import track

MISSING_ROSBAGS = "reading bag files needs the rosbags package: pip install 'vinetrain[bags]' (or pip install rosbags)"
MANIFEST_COLUMNS = ("file", "site", "orientation", "sequence_index", "stamp_ns", "depth_skew_ms")
ORIENTATION = "unknown"  # a recording does not say where the camera looked; build-dataset reads it as unknown
FORMATS = ("jpg", "png")

IMAGE = "sensor_msgs/msg/Image"
COMPRESSED = "sensor_msgs/msg/CompressedImage"
# Tried in order when no topic is given: the realsense2_camera driver's names, then a RealSense recording's.
COLOUR_TOPICS = ("/camera/color/image_raw", "/device_0/sensor_*/Color_0/image/data")
DEPTH_TOPICS = (
    "/camera/aligned_depth_to_color/image_raw",
    "/camera/depth/image_rect_raw",
    "/device_0/sensor_*/Depth_0/image/data",
)
ALIGNED_DEPTH = DEPTH_TOPICS[0]
COLOUR_CHANNELS = {"rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4, "mono8": 1}
TO_RGB = {"bgr8": cv2.COLOR_BGR2RGB, "rgba8": cv2.COLOR_RGBA2RGB, "bgra8": cv2.COLOR_BGRA2RGB,
          "mono8": cv2.COLOR_GRAY2RGB}
RGB_ENCODINGS = ("rgb8", "bgr8", "rgba8", "bgra8")  # mono8 is left out of the guess: it is the infrared stream
# 16-bit depth is in depth units (millimetres unless a RealSense recording says otherwise); 32FC1 in metres.
# librealsense records Z16 depth as mono16.
DEPTH_DTYPES = {"16UC1": "u2", "mono16": "u2", "32FC1": "f4"}
MM = 0.001


@dataclass(frozen=True)
class Topic:
    """An image topic of a bag, with what its first message says (for the choice and for messages)."""

    name: str
    msgtype: str
    count: int
    encoding: str = ""  # of an Image; the format of a CompressedImage
    width: int = 0
    height: int = 0

    def describe(self) -> str:
        size = f", {self.width}x{self.height}" if self.width else ""
        return f"{self.name} ({self.msgtype}, {self.encoding or '?'}{size}, {self.count} messages)"


@dataclass(frozen=True)
class _Job:
    """One colour frame to write and the depth frame paired with it; ordinals count a topic's messages."""

    frame: int
    colour: int
    depth: int
    stamp_ns: int
    skew_ns: int


def is_bag(path: str | Path) -> bool:
    """A ROS 1 bag file (RealSense recordings included) or a ROS 2 bag folder."""
    path = Path(path)
    if path.is_dir():
        return (path / "metadata.yaml").is_file()
    return path.suffix.lower() == ".bag"


def bag_stem(bag: Path) -> str:
    # A ROS 2 bag is a folder: its whole name, which often carries a dotted date, is the recording's name.
    return bag.name if bag.is_dir() else bag.stem


def extract_bag(
    bag: str | Path,
    out: str | Path,
    rgb_topic: str | None = None,
    depth_topic: str | None = None,
    every: int = 1,
    max_skew_ms: float = 50,
    overwrite: bool = False,
    image_format: str = "jpg",
) -> list[dict]:
    """Write one colour frame in `every` of `bag` with the depth frame nearest in time into `out`.

    Colour frames go in header stamp order; each is paired with the depth frame of the nearest header stamp, and
    skipped (counted in a warning) when that one is more than `max_skew_ms` away. Depth must be aligned to colour
    (same size). Returns the manifest rows, in sequence order.
    """
    bag, out = Path(bag), Path(out)
    _check_options(bag, every, max_skew_ms, image_format)
    refuse_overlap(out, [bag])
    with _open(bag) as reader:
        colour, depth = _choose_topics(bag, reader, rgb_topic, depth_topic)
        jobs, skipped, total = _plan(bag, reader, colour, depth, every, max_skew_ms)
        scale = _depth_scale(bag, reader, depth.name)
        rows = _write(bag, out, reader, colour, depth, jobs, scale, image_format, overwrite)
    if skipped:
        warnings.warn(f"{bag}: {skipped} of {total} colour frame(s) skipped: no depth frame within {max_skew_ms:g} "
                      "ms of their stamp (--max-skew-ms)", VinetrainWarning, stacklevel=2)
    return rows


def _check_options(bag: Path, every: int, max_skew_ms: float, image_format: str) -> None:
    if not bag.exists():
        raise VinetrainError(f"{bag}: bag not found")
    if every < 1:
        raise VinetrainError(f"--every must be at least 1, got {every}")
    if not (math.isfinite(max_skew_ms) and max_skew_ms >= 0):
        raise VinetrainError(f"--max-skew-ms must be a duration of 0 or more milliseconds, got {max_skew_ms!r}")
    if image_format not in FORMATS:
        raise VinetrainError(f"--format must be one of {', '.join(FORMATS)}, got {image_format!r}")


# --- reading -----------------------------------------------------------------------------------------------------


def _rosbags() -> tuple[Any, Any, tuple[type[BaseException], ...]]:
    """AnyReader, the typestore for bags without definitions, and the errors of a bag that cannot be read."""
    try:
        from rosbags.highlevel import AnyReader, AnyReaderError
        from rosbags.rosbag1 import ReaderError as Reader1Error
        from rosbags.rosbag2 import ReaderError as Reader2Error
        from rosbags.serde import SerdeError
        from rosbags.typesys import Stores, get_typestore
    except ImportError as exc:
        raise VinetrainError(MISSING_ROSBAGS) from exc
    # A damaged file can also fail in the decoding of a record (bytes that are not UTF-8, a short struct).
    errors = (AnyReaderError, Reader1Error, Reader2Error, SerdeError, OSError, ValueError, KeyError, struct.error)
    return AnyReader, get_typestore(Stores.ROS2_HUMBLE), errors


class _Reader:
    """An open bag: its image topics and their messages, deserialised, with rosbags' errors as VinetrainError."""

    def __init__(self, bag: Path, reader: Any, errors: tuple[type[BaseException], ...]) -> None:
        self.bag, self.reader, self.errors = bag, reader, errors

    @contextlib.contextmanager
    def _reading(self) -> Iterator[None]:
        try:
            yield
        except self.errors as exc:
            raise VinetrainError(f"{self.bag}: cannot read the recording ({exc})") from exc

    def msgtypes(self) -> dict[str, tuple[str | None, int]]:
        with self._reading():
            return {name: (info.msgtype, info.msgcount) for name, info in self.reader.topics.items()}

    def messages(self, topics: Sequence[str]) -> Iterator[tuple[str, int, Any]]:
        """(topic, receive time ns, message) in the bag's order; the same order on every call."""
        with self._reading():
            connections = [c for c in self.reader.connections if c.topic in topics]
            for connection, time_ns, raw in self.reader.messages(connections=connections):
                yield connection.topic, time_ns, self.reader.deserialize(raw, connection.msgtype)

    def first(self, topic: str) -> Any | None:
        with contextlib.closing(self.messages([topic])) as messages:
            return next((msg for _, _, msg in messages), None)


@contextlib.contextmanager
def _open(bag: Path) -> Iterator[_Reader]:
    any_reader, typestore, errors = _rosbags()
    try:
        reader = any_reader([bag], default_typestore=typestore)
        reader.open()
    except errors as exc:
        raise VinetrainError(f"{bag}: not a readable ROS 1 or ROS 2 bag ({exc})") from exc
    try:
        yield _Reader(bag, reader, errors)
    finally:
        reader.close()


# --- topics ------------------------------------------------------------------------------------------------------


def image_topics(reader: _Reader) -> dict[str, Topic]:
    topics = {}
    for name, (msgtype, count) in sorted(reader.msgtypes().items()):
        if msgtype not in (IMAGE, COMPRESSED) or count == 0:
            continue
        msg = reader.first(name)
        if msg is None:  # a count in ROS 2 metadata that the storage does not hold
            continue
        if msgtype == IMAGE:
            topics[name] = Topic(name, msgtype, count, msg.encoding, int(msg.width), int(msg.height))
        else:
            topics[name] = Topic(name, msgtype, count, msg.format)
    return topics


def _listing(topics: dict[str, Topic]) -> str:
    return "; ".join(t.describe() for t in topics.values()) if topics else "none"


def _choose_topics(bag: Path, reader: _Reader, rgb_topic: str | None, depth_topic: str | None) -> tuple[Topic, Topic]:
    topics = image_topics(reader)
    colour = _choose(bag, topics, rgb_topic, COLOUR_TOPICS, _is_colour_guess, "colour", "--rgb-topic")
    depth = _choose(bag, topics, depth_topic, DEPTH_TOPICS, _is_depth_guess, "depth", "--depth-topic")
    if colour.name == depth.name:
        raise VinetrainError(f"{bag}: the colour and the depth topic are both {colour.name}")
    _check_kinds(bag, colour, depth, topics)
    return colour, depth


def _is_colour_guess(topic: Topic) -> bool:
    return topic.msgtype == IMAGE and topic.encoding in RGB_ENCODINGS


def _is_depth_guess(topic: Topic) -> bool:
    return topic.msgtype == IMAGE and topic.encoding in DEPTH_DTYPES


def _choose(bag: Path, topics: dict[str, Topic], given: str | None, patterns: Sequence[str],
            guess: Callable[[Topic], bool], kind: str, option: str) -> Topic:
    found = f"image topics found: {_listing(topics)}"
    if given is not None:
        if given not in topics:
            raise VinetrainError(f"{bag}: no image topic {given} with messages ({option}); {found}")
        return topics[given]
    for pattern in patterns:
        hits = [t for name, t in topics.items() if fnmatch.fnmatchcase(name, pattern)]
        if len(hits) == 1:
            return hits[0]
        if hits:
            raise VinetrainError(f"{bag}: several {kind} topics match {pattern}; choose one with {option}; {found}")
    hits = [t for t in topics.values() if guess(t)]
    if len(hits) == 1:
        return hits[0]
    which = "several" if hits else "no"
    raise VinetrainError(f"{bag}: {which} {kind} image topics to choose from; name one with {option}; {found}")


def _check_kinds(bag: Path, colour: Topic, depth: Topic, topics: dict[str, Topic]) -> None:
    if colour.msgtype == IMAGE and colour.encoding not in COLOUR_CHANNELS:
        raise VinetrainError(f"{bag}: {colour.name} has encoding {colour.encoding!r}, not a colour encoding vinetrain "
                             f"reads ({', '.join(COLOUR_CHANNELS)}); choose another with --rgb-topic")
    if colour.msgtype == COMPRESSED and "compresseddepth" in colour.encoding.lower():
        raise VinetrainError(f"{bag}: {colour.name} holds compressed depth, not colour; choose another with "
                             "--rgb-topic")
    if depth.msgtype != IMAGE or depth.encoding not in DEPTH_DTYPES:
        raise VinetrainError(f"{bag}: {depth.name} is {depth.msgtype} {depth.encoding!r}, not a raw depth image "
                             f"(sensor_msgs/msg/Image, {' or '.join(DEPTH_DTYPES)}); choose another with --depth-topic")
    if colour.width and (colour.width, colour.height) != (depth.width, depth.height):
        _refuse_unaligned(bag, colour, depth, (depth.height, depth.width), (colour.height, colour.width))


def _refuse_unaligned(bag: Path, colour: Topic, depth: Topic, depth_shape: tuple, colour_shape: tuple) -> NoReturn:
    raise VinetrainError(
        f"{bag}: depth frames of {depth.name} are {depth_shape[1]}x{depth_shape[0]} but colour frames of "
        f"{colour.name} are {colour_shape[1]}x{colour_shape[0]}: depth must be aligned to colour, pixel for pixel. "
        f"Record {ALIGNED_DEPTH} (realsense2_camera with align_depth:=true) and pass it with --depth-topic"
    )


def _depth_scale(bag: Path, reader: _Reader, depth_topic: str) -> float:
    """Metres per unit of 16-bit depth: a RealSense recording stores its sensor's depth units (an L515 records
    0.25 mm ones); everything else uses the ROS convention, millimetres."""
    if not depth_topic.startswith("/device_0/sensor_"):
        return MM
    sensor = depth_topic.split("/")[2]
    topic = f"/device_0/{sensor}/option/Depth_Units/value"
    if topic not in reader.msgtypes():
        return MM
    msg = reader.first(topic)
    units = float(getattr(msg, "data", 0.0)) if msg is not None else 0.0
    return units if math.isfinite(units) and units > 0 else MM


# --- pairing -----------------------------------------------------------------------------------------------------


def _stamp_ns(msg: Any) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def _stamps(reader: _Reader, colour: str, depth: str) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Topic -> header stamps and receive times of its messages, in the order `messages` gives them."""
    stamps: dict[str, tuple[list[int], list[int]]] = {colour: ([], []), depth: ([], [])}
    for topic, time_ns, msg in reader.messages([colour, depth]):
        stamps[topic][0].append(_stamp_ns(msg))
        stamps[topic][1].append(time_ns)
    return {topic: (np.asarray(header, np.int64), np.asarray(received, np.int64))
            for topic, (header, received) in stamps.items()}


def _plan(bag: Path, reader: _Reader, colour: Topic, depth: Topic, every: int,
          max_skew_ms: float) -> tuple[list[_Job], int, int]:
    """The frames to write, the number skipped for want of a depth frame near enough, and the colour frames
    considered."""
    stamps = _stamps(reader, colour.name, depth.name)
    (colour_stamps, colour_received), (depth_stamps, depth_received) = stamps[colour.name], stamps[depth.name]
    if not (colour_stamps.all() and depth_stamps.all()):
        # A driver that leaves header stamps at zero: the recorder's receive times are the only clock left, and
        # both topics must then use it, or skews would compare two clocks.
        warnings.warn(f"{bag}: some messages of {colour.name} or {depth.name} have no header stamp; pairing them by "
                      "the time they were recorded", VinetrainWarning, stacklevel=3)
        colour_stamps, depth_stamps = colour_received, depth_received
    jobs = match(colour_stamps, depth_stamps, every, round(max_skew_ms * 1e6))
    considered = len(range(0, len(colour_stamps), every))
    if not jobs:
        nearest = _nearest_skew_ms(colour_stamps, depth_stamps)
        raise VinetrainError(f"{bag}: no colour frame of {colour.name} has a depth frame of {depth.name} within "
                             f"{max_skew_ms:g} ms (the nearest is {nearest:.1f} ms away); raise --max-skew-ms")
    return jobs, considered - len(jobs), considered


def match(colour: np.ndarray, depth: np.ndarray, every: int, max_skew_ns: int) -> list[_Job]:
    """Pair colour frames 0, every, 2 * every, ... (in stamp order) with the depth frame of the nearest stamp."""
    colour_order = np.argsort(colour, kind="stable")
    depth_order = np.argsort(depth, kind="stable")
    sorted_depth = depth[depth_order]
    jobs = []
    for frame in range(0, len(colour_order), every):
        ordinal = int(colour_order[frame])
        stamp = int(colour[ordinal])
        position = int(np.searchsorted(sorted_depth, stamp))
        candidates = [p for p in (position - 1, position) if 0 <= p < len(sorted_depth)]
        best = min(candidates, key=lambda p: abs(int(sorted_depth[p]) - stamp))
        skew = abs(int(sorted_depth[best]) - stamp)
        if skew <= max_skew_ns:
            jobs.append(_Job(frame, ordinal, int(depth_order[best]), stamp, skew))
    return jobs


def _nearest_skew_ms(colour: np.ndarray, depth: np.ndarray) -> float:
    jobs = match(colour, depth, 1, np.iinfo(np.int64).max)
    return min(j.skew_ns for j in jobs) / 1e6


def _pairs(reader: _Reader, colour: Topic, depth: Topic, jobs: Sequence[_Job],
           scale: float) -> Iterator[tuple[_Job, np.ndarray, np.ndarray]]:
    """(job, RGB, depth in metres) of each job, decoding only the messages needed, in the bag's order.

    Frames wait in memory only until their partner comes by; a depth frame shared by several colour frames (a
    slower depth stream) until the last of them.
    """
    by_colour = {job.colour: job for job in jobs}
    users = Counter(job.depth for job in jobs)
    waiting: dict[int, list[tuple[_Job, np.ndarray]]] = defaultdict(list)  # depth ordinal -> colour frames
    held: dict[int, np.ndarray] = {}
    ordinals = {colour.name: -1, depth.name: -1}
    for topic, _, msg in reader.messages([colour.name, depth.name]):
        ordinals[topic] += 1
        ordinal = ordinals[topic]
        if topic == colour.name and ordinal in by_colour:
            job = by_colour[ordinal]
            rgb = decode_colour(msg, f"{reader.bag}: {topic} message {ordinal}")
            if job.depth in held:
                yield job, rgb, _use(held, users, job.depth)
            else:
                waiting[job.depth].append((job, rgb))
        elif topic == depth.name and ordinal in users:
            held[ordinal] = decode_depth(msg, scale, f"{reader.bag}: {topic} message {ordinal}")
            for job, rgb in waiting.pop(ordinal, []):
                yield job, rgb, _use(held, users, ordinal)


def _use(held: dict[int, np.ndarray], users: Counter, ordinal: int) -> np.ndarray:
    depth = held[ordinal]
    users[ordinal] -= 1
    if users[ordinal] == 0:
        del held[ordinal]
    return depth


# --- decoding ----------------------------------------------------------------------------------------------------


def _pixels(msg: Any, channels: int, dtype: str, where: str) -> np.ndarray:
    """The height x width x channels pixels of a sensor_msgs/Image, without the padding at the end of its rows."""
    height, width = int(msg.height), int(msg.width)
    kind = np.dtype(dtype).newbyteorder(">" if msg.is_bigendian else "<")
    row_bytes = width * channels * kind.itemsize
    step = int(msg.step) or row_bytes
    data = np.asarray(msg.data, dtype=np.uint8).ravel()
    # Some publishers leave out the padding of the last row: only the bytes of its pixels are required.
    if height == 0 or width == 0 or step < row_bytes or data.size < step * (height - 1) + row_bytes:
        raise VinetrainError(f"{where}: {data.size} bytes do not hold a {width}x{height} {msg.encoding} image of "
                             f"step {step}")
    if data.size < step * height:
        data = np.concatenate([data, np.zeros(step * height - data.size, np.uint8)])
    rows = np.ascontiguousarray(data[: step * height].reshape(height, step)[:, :row_bytes])
    return rows.view(kind).reshape(height, width, channels)


def decode_colour(msg: Any, where: str) -> np.ndarray:
    """RGB uint8 of a sensor_msgs/Image or CompressedImage (JPEG or PNG)."""
    if hasattr(msg, "format"):
        data = np.asarray(msg.data, dtype=np.uint8).ravel()
        bgr = cv2.imdecode(data, cv2.IMREAD_COLOR) if data.size else None
        if bgr is None:
            raise VinetrainError(f"{where}: compressed image ({msg.format or 'no format'}) cannot be decoded")
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    channels = COLOUR_CHANNELS.get(msg.encoding)
    if channels is None:
        raise VinetrainError(f"{where}: encoding {msg.encoding!r} is not one of {', '.join(COLOUR_CHANNELS)}")
    pixels = _pixels(msg, channels, "u1", where)
    if msg.encoding == "rgb8":
        return pixels.copy()
    return cv2.cvtColor(pixels if channels > 1 else pixels[:, :, 0], TO_RGB[msg.encoding])


def decode_depth(msg: Any, scale: float, where: str) -> np.ndarray:
    """Depth in metres (float32, 0 = no data) of a 16UC1/mono16 (units of `scale` metres) or 32FC1 Image."""
    dtype = DEPTH_DTYPES.get(msg.encoding)
    if dtype is None:
        raise VinetrainError(f"{where}: encoding {msg.encoding!r} is not a depth encoding ({', '.join(DEPTH_DTYPES)})")
    pixels = _pixels(msg, 1, dtype, where)[:, :, 0]
    if dtype == "u2":
        return (pixels.astype(np.float64) * scale).astype(np.float32)
    metres = pixels.astype(np.float32)
    # Float depth marks no data with NaN or infinity; the uint16 PNG marks it with 0.
    metres[~np.isfinite(metres) | (metres < 0)] = 0.0
    return metres


# --- writing -----------------------------------------------------------------------------------------------------


def _write(bag: Path, out: Path, reader: _Reader, colour: Topic, depth: Topic, jobs: list[_Job], scale: float,
           image_format: str, overwrite: bool) -> list[dict]:
    stem = bag_stem(bag)
    sequence = {job.colour: i for i, job in enumerate(jobs)}
    rows = []
    with staged_dir(out, overwrite) as staging:
        pairs = track(_pairs(reader, colour, depth, jobs, scale), f"frames of {bag.name}", len(jobs))
        for job, rgb, metres in pairs:
            if rgb.shape[:2] != metres.shape:
                _refuse_unaligned(bag, colour, depth, metres.shape, rgb.shape[:2])
            name = f"{stem}_{job.frame:06d}"
            image = write_rgb(staging / "images" / f"{name}.{image_format}", rgb)
            write_depth(staging / "depth" / f"{name}.png", metres)
            rows.append({
                "file": image.name,
                "site": stem,
                "orientation": ORIENTATION,
                "sequence_index": sequence[job.colour],
                "stamp_ns": job.stamp_ns,
                "depth_skew_ms": round(job.skew_ns / 1e6, 3),
            })
        if len(rows) != len(jobs):  # a message read in the first pass and not in the second: the file changed
            raise VinetrainError(f"{bag}: {len(jobs) - len(rows)} frame(s) vanished while reading; was the bag "
                                 "being written?")
        rows.sort(key=lambda row: row["sequence_index"])
        write_csv(staging / "manifest.csv", rows, MANIFEST_COLUMNS)
    return rows


@contextlib.contextmanager
def extracted(bag: str | Path) -> Iterator[Path]:
    """The bag's frames extracted (every frame, the default topics) into a temporary site folder, for one run of
    a command that takes a site: `control`, `control-eval`."""
    with tempfile.TemporaryDirectory(prefix="vinetrain-bag-") as folder:
        site = Path(folder) / bag_stem(Path(bag))
        extract_bag(bag, site)
        yield site
