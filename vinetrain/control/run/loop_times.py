"""Where the per-frame loop of `vinetrain control` spends its time, stage by stage.

    read        decoding the frame and its depth (JPEG / PNG, a video, a bag's messages)      reader thread
    prepare     resizing and scaling for the network (FramePipeline.prepare)                    reader thread
    wait        the loop waiting for the next prepared frame (and drawing the progress bar)     loop
    network     inference and the threshold                                                     loop
    controller  fusion, depth cut, control law, EMA                                             loop
    record      the command's CSV row                                                           loop

A stage's share is its mean time over the wall time per frame. The loop's shares add up to about 1; the reader's
run beside them (read ahead), so a reader share below 1 means decoding keeps ahead of the network, and `wait`
is what it failed to hide. Without read-ahead the reader's stages run in the loop, while it waits: `wait` is then
the rest of that wait, so that all six shares add up to about 1.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager

READER_STAGES = ("read", "prepare")
LOOP_STAGES = ("wait", "network", "controller", "record")
STAGES = READER_STAGES + LOOP_STAGES


class LoopTimes:
    def __init__(self) -> None:
        self.seconds: dict[str, float] = dict.fromkeys(STAGES, 0.0)
        self.frames = 0
        self.wall_seconds = 0.0

    def add(self, stage: str, seconds: float) -> None:
        # Each stage is written by one thread only (the reader's or the loop's), so no lock is needed.
        self.seconds[stage] += seconds

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        start = time.perf_counter()
        try:
            yield
        finally:
            self.add(name, time.perf_counter() - start)

    def summary(self, read_ahead: int) -> dict:
        """frames, seconds (wall, first frame asked to last command), frames_per_second, and per stage its mean
        ms per frame, share of the wall time per frame and thread."""
        frames = max(self.frames, 1)
        wall_ms = 1e3 * self.wall_seconds / frames
        seconds = dict(self.seconds)
        if not read_ahead:  # the reading was timed inside the wait too: counted once
            seconds["wait"] = max(0.0, seconds["wait"] - sum(seconds[stage] for stage in READER_STAGES))
        return {
            "frames": self.frames,
            "seconds": round(self.wall_seconds, 4),
            "frames_per_second": round(self.frames / self.wall_seconds, 1) if self.wall_seconds > 0 else None,
            "read_ahead": read_ahead,
            "stages": {
                stage: {"ms": round(1e3 * seconds[stage] / frames, 4),
                        "share": round(1e3 * seconds[stage] / frames / wall_ms, 4) if wall_ms > 0 else None,
                        "thread": "reader" if stage in READER_STAGES and read_ahead else "loop"}
                for stage in STAGES
            },
        }


def describe(summary: dict) -> str:
    """One line: frames/s and each stage's ms and share."""
    parts = ", ".join(f"{stage} {value['ms']:.2f} ms ({100 * (value['share'] or 0):.0f}%)"
                      for stage, value in summary["stages"].items())
    ahead = f"read {summary['read_ahead']} frames ahead" if summary["read_ahead"] else "no read-ahead"
    rate = summary["frames_per_second"]
    return f"{summary['frames']} frames at {rate if rate is not None else '-'} frames/s ({ahead}): {parts}"
