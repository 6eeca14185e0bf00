"""Latency of one inference, measured the same way wherever vinetrain reports it (prune, export, bench)."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class Latency:
    mean_ms: float
    std_ms: float
    p50_ms: float
    p90_ms: float
    runs: int

    def as_dict(self) -> dict:
        return asdict(self)


def time_calls(call: Callable[[], object], runs: int, warmup: int, min_seconds: float = 0.0,
               clock: Callable[[], float] = time.perf_counter) -> Latency:
    """Time `call` `runs` times after `warmup` untimed calls, and go on until `min_seconds` have passed."""
    for _ in range(warmup):
        call()
    durations = []
    start = clock()
    while len(durations) < runs or clock() - start < min_seconds:
        before = clock()
        call()
        durations.append(clock() - before)
    ms = np.asarray(durations) * 1e3
    return Latency(float(ms.mean()), float(ms.std()), float(np.percentile(ms, 50)), float(np.percentile(ms, 90)),
                   len(ms))


def ort_session(model: str | Path | bytes, threads: int | None = None, optimize: bool = True,
                providers: tuple[str, ...] = ("CPUExecutionProvider",)):
    """An ONNX Runtime session as vinetrain runs it: all graph optimisations (or none), `threads` intra-op
    threads (None: ONNX Runtime's default, one per core)."""
    import onnxruntime

    options = onnxruntime.SessionOptions()
    options.graph_optimization_level = (onnxruntime.GraphOptimizationLevel.ORT_ENABLE_ALL if optimize
                                        else onnxruntime.GraphOptimizationLevel.ORT_DISABLE_ALL)
    if threads is not None:
        options.intra_op_num_threads = threads
    source = model if isinstance(model, bytes) else str(model)
    return onnxruntime.InferenceSession(source, options, providers=list(providers))


def ort_latency(model: str | Path | bytes, input_size: tuple[int, int], threads: int | None = 2, runs: int = 100,
                warmup: int = 10) -> Latency:
    """Batch-1 latency of an ONNX model in ONNX Runtime on the CPU."""
    session = ort_session(model, threads)
    feed = {session.get_inputs()[0].name: np.random.default_rng(0).random((1, 3, *input_size), dtype=np.float32)}
    return time_calls(lambda: session.run(None, feed), runs, warmup)
