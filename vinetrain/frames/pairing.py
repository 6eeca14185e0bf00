"""Colour frames paired with the depth frame nearest in time: which pairs (from stamps alone), then the pairs
themselves as the messages stream by. Nothing here reads a file or knows a message type."""

from __future__ import annotations

from collections import Counter, defaultdict
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np

Colour = TypeVar("Colour")
Depth = TypeVar("Depth")


@dataclass(frozen=True)
class Job:
    """One colour frame to write and the depth frame paired with it; ordinals count a topic's messages."""

    frame: int  # the colour frame's number in stamp order
    colour: int
    depth: int
    stamp_ns: int
    skew_ns: int


def match(colour: np.ndarray, depth: np.ndarray, every: int, max_skew_ns: int) -> list[Job]:
    """Pair colour frames 0, every, 2 * every, ... (in stamp order) with the depth frame of the nearest stamp,
    leaving out those whose nearest depth frame is more than `max_skew_ns` away."""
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
            jobs.append(Job(frame, ordinal, int(depth_order[best]), stamp, skew))
    return jobs


def nearest_skew_ms(colour: np.ndarray, depth: np.ndarray) -> float:
    """The smallest skew of any colour frame to its nearest depth frame, for an error that says how far off."""
    jobs = match(colour, depth, 1, np.iinfo(np.int64).max)
    return min(j.skew_ns for j in jobs) / 1e6


def paired(stream: Iterable[tuple[bool, Any]], jobs: Sequence[Job], colour: Callable[[int, Any], Colour],
           depth: Callable[[int, Any], Depth]) -> Iterator[tuple[Job, Colour, Depth]]:
    """(job, colour, depth) of each job from a stream of (is colour, message), in the stream's order.

    `colour` and `depth` decode a message given its ordinal, and are called only for the messages of a job.
    Frames wait in memory only until their partner comes by; a depth frame shared by several colour frames (a
    slower depth stream) until the last of them.
    """
    by_colour = {job.colour: job for job in jobs}
    users = Counter(job.depth for job in jobs)
    waiting: dict[int, list[tuple[Job, Colour]]] = defaultdict(list)  # depth ordinal -> colour frames
    held: dict[int, Depth] = {}
    ordinals = {True: -1, False: -1}
    for is_colour, msg in stream:
        ordinals[is_colour] += 1
        ordinal = ordinals[is_colour]
        if is_colour and ordinal in by_colour:
            job = by_colour[ordinal]
            frame = colour(ordinal, msg)
            if job.depth in held:
                yield job, frame, _use(held, users, job.depth)
            else:
                waiting[job.depth].append((job, frame))
        elif not is_colour and ordinal in users:
            held[ordinal] = depth(ordinal, msg)
            for job, frame in waiting.pop(ordinal, []):
                yield job, frame, _use(held, users, ordinal)


def _use(held: dict[int, Depth], users: Counter, ordinal: int) -> Depth:
    frame = held[ordinal]
    users[ordinal] -= 1
    if users[ordinal] == 0:
        del held[ordinal]
    return frame
