"""Items of an iterator made in a thread ahead of the loop that takes them.

    for item in read_ahead(frames, depth=8): ...

Decoding a frame (cv2.imdecode, PNG inflate, resizing) releases the GIL, as ONNX Runtime's inference does, so
a reader thread decodes the next frames on the other core while the network runs: the loop then pays
max(read, network) per frame rather than their sum. At most `depth` items wait, so a long recording is not read
into memory. An exception of the iterator is raised in the loop, at the item where it happened; a loop that stops
early (break, an exception of its own) stops the thread.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Iterable, Iterator
from typing import TypeVar

from vinetrain.core.errors import VinetrainError

T = TypeVar("T")

DEFAULT_READ_AHEAD = 8  # frames: enough to ride out one slow frame, a few MB at camera resolution
# Past a few slow frames more depth hides nothing, and each frame waiting holds its colour, depth and network
# input (about 15 MB at 1920x1080): 64 are about a gigabyte there.
MAX_READ_AHEAD = 64


def check_read_ahead(depth: int) -> None:
    """Refuse, before any work, a depth that is negative or would hold more frames than can help."""
    if not 0 <= depth <= MAX_READ_AHEAD:
        raise VinetrainError(f"--read-ahead {depth}: give 0 (off) to {MAX_READ_AHEAD} frames; each waiting frame "
                             "holds its images in memory, and more than a few slow frames' worth hides nothing")
_END = object()  # after the last item


class _Failed:
    def __init__(self, error: BaseException) -> None:
        self.error = error


def read_ahead(items: Iterable[T], depth: int = DEFAULT_READ_AHEAD) -> Iterator[T]:
    """`items`, in order, each made by a thread up to `depth` items ahead of the caller."""
    if depth < 1:
        raise VinetrainError(f"read-ahead depth must be at least 1, got {depth}")
    ready: queue.Queue = queue.Queue(maxsize=depth)
    stop = threading.Event()

    def put(value: object) -> bool:
        # Waits for room, but gives up once the caller has gone, so the thread never blocks for ever.
        while not stop.is_set():
            try:
                ready.put(value, timeout=0.05)
                return True
            except queue.Full:
                continue
        return False

    def produce() -> None:
        try:
            for item in items:
                if not put(item):
                    return
        except BaseException as error:  # noqa: BLE001 (handed to the caller, which raises it)
            put(_Failed(error))
            return
        put(_END)

    thread = threading.Thread(target=produce, name="vinetrain-read-ahead", daemon=True)
    thread.start()
    try:
        while True:
            value = ready.get()
            if value is _END:
                return
            if isinstance(value, _Failed):
                raise value.error
            yield value
    finally:
        stop.set()
        thread.join()
