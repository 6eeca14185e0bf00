"""Latency of one inference, measured the same way wherever vinetrain reports it (prune, export, bench)."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from vinetrain.runtime.sessions import ort_session


@dataclass(frozen=True)
class Latency:
    mean_ms: float
    std_ms: float
    p50_ms: float
    p90_ms: float
    runs: int

    def as_dict(self) -> dict:
        return asdict(self)


def time_until(call: Callable[[], object], runs: int, min_seconds: float = 0.0,
               clock: Callable[[], float] = time.perf_counter) -> Latency:
    """Time every call of `call` until it ran at least `runs` times and for at least `min_seconds`."""
    durations: list[float] = []
    start = clock()
    while len(durations) < runs or clock() - start < min_seconds:
        before = clock()
        call()
        durations.append(clock() - before)
    ms = np.asarray(durations) * 1e3
    return Latency(float(ms.mean()), float(ms.std()), float(np.percentile(ms, 50)), float(np.percentile(ms, 90)),
                   len(ms))


def time_calls(call: Callable[[], object], runs: int, warmup: int, min_seconds: float = 0.0,
               clock: Callable[[], float] = time.perf_counter) -> Latency:
    """`time_until` after `warmup` untimed calls."""
    for _ in range(warmup):
        call()
    return time_until(call, runs, min_seconds, clock)


def ort_latency(model: str | Path | bytes, input_size: tuple[int, int], threads: int | None = 2, runs: int = 100,
                warmup: int = 10) -> Latency:
    """Batch-1 latency of an ONNX model in ONNX Runtime on the CPU."""
    session = ort_session(model, threads=threads)
    feed = {session.get_inputs()[0].name: np.random.default_rng(0).random((1, 3, *input_size), dtype=np.float32)}
    return time_calls(lambda: session.run(None, feed), runs, warmup)
