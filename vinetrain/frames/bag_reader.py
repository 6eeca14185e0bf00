"""An open ROS 1 (`.bag`, RealSense recordings included) or ROS 2 bag (a folder with metadata.yaml and .db3 or
.mcap files), and the choice of its colour and depth topics.

Read with the pure-Python `rosbags` package, an optional dependency imported only here, when a bag is opened;
its errors come out as VinetrainError naming the bag.
"""

from __future__ import annotations

import contextlib
import fnmatch
import math
import struct
from collections.abc import Callable, Generator, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

import numpy as np

from vinetrain.core.errors import VinetrainError
from vinetrain.frames.messages import COLOUR_CHANNELS, DEPTH_DTYPES, MM, stamp_ns

MISSING_ROSBAGS = "reading bag files needs the rosbags package: pip install 'vinetrain[bags]' (or pip install rosbags)"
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
RGB_ENCODINGS = ("rgb8", "bgr8", "rgba8", "bgra8")  # mono8 is left out of the guess: it is the infrared stream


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


class BagReader:
    """An open bag: its topics and their messages, deserialised, with rosbags' errors as VinetrainError."""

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

    def messages(self, topics: Sequence[str]) -> Generator[tuple[str, int, Any], None, None]:
        """(topic, receive time ns, message) in the bag's order; the same order on every call."""
        with self._reading():
            connections = [c for c in self.reader.connections if c.topic in topics]
            for connection, time_ns, raw in self.reader.messages(connections=connections):
                yield connection.topic, time_ns, self.reader.deserialize(raw, connection.msgtype)

    def first(self, topic: str) -> Any | None:
        with contextlib.closing(self.messages([topic])) as messages:
            return next((msg for _, _, msg in messages), None)

    def stamps(self, topics: Sequence[str]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Topic -> header stamps and receive times (ns) of its messages, in the order `messages` gives them."""
        stamps: dict[str, tuple[list[int], list[int]]] = {topic: ([], []) for topic in topics}
        for topic, time_ns, msg in self.messages(topics):
            stamps[topic][0].append(stamp_ns(msg))
            stamps[topic][1].append(time_ns)
        return {topic: (np.asarray(header, np.int64), np.asarray(received, np.int64))
                for topic, (header, received) in stamps.items()}

    def depth_scale(self, depth_topic: str) -> float:
        """Metres per unit of 16-bit depth: a RealSense recording stores its sensor's depth units (an L515 records
        0.25 mm ones); everything else uses the ROS convention, millimetres."""
        if not depth_topic.startswith("/device_0/sensor_"):
            return MM
        sensor = depth_topic.split("/")[2]
        topic = f"/device_0/{sensor}/option/Depth_Units/value"
        if topic not in self.msgtypes():
            return MM
        msg = self.first(topic)
        units = float(getattr(msg, "data", 0.0)) if msg is not None else 0.0
        return units if math.isfinite(units) and units > 0 else MM


@contextlib.contextmanager
def open_bag(bag: Path) -> Iterator[BagReader]:
    any_reader, typestore, errors = _rosbags()
    try:
        reader = any_reader([bag], default_typestore=typestore)
        reader.open()
    except errors as exc:
        raise VinetrainError(f"{bag}: not a readable ROS 1 or ROS 2 bag ({exc})") from exc
    try:
        yield BagReader(bag, reader, errors)
    finally:
        reader.close()


# --- topics ------------------------------------------------------------------------------------------------------


def image_topics(reader: BagReader) -> dict[str, Topic]:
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


def choose_topics(reader: BagReader, rgb_topic: str | None, depth_topic: str | None) -> tuple[Topic, Topic]:
    """The colour and depth topics: those given, else the first default name present, else the only topic of a
    fitting encoding; checked to be a colour and a raw depth image of the same size."""
    bag, topics = reader.bag, image_topics(reader)
    colour = _choose(bag, topics, rgb_topic, COLOUR_TOPICS, _is_colour_guess, "colour", "--rgb-topic")
    depth = _choose(bag, topics, depth_topic, DEPTH_TOPICS, _is_depth_guess, "depth", "--depth-topic")
    if colour.name == depth.name:
        raise VinetrainError(f"{bag}: the colour and the depth topic are both {colour.name}")
    _check_kinds(bag, colour, depth)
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


def _check_kinds(bag: Path, colour: Topic, depth: Topic) -> None:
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
        refuse_unaligned(bag, colour, depth, (depth.height, depth.width), (colour.height, colour.width))


def refuse_unaligned(bag: Path, colour: Topic, depth: Topic, depth_shape: tuple, colour_shape: tuple) -> NoReturn:
    """Depth of another size than colour: the topic choice checks the first frames, the writer every pair (a
    CompressedImage says its size only when decoded)."""
    raise VinetrainError(
        f"{bag}: depth frames of {depth.name} are {depth_shape[1]}x{depth_shape[0]} but colour frames of "
        f"{colour.name} are {colour_shape[1]}x{colour_shape[0]}: depth must be aligned to colour, pixel for pixel. "
        f"Record {ALIGNED_DEPTH} (realsense2_camera with align_depth:=true) and pass it with --depth-topic"
    )
