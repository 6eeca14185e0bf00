"""The ways `vinetrain bench` runs a model: one callable per row, built before any timing starts.

    PyTorch eager                       GO = N (the checkpoint's network, no graph compilation)
    ONNX Runtime, no optimisation       GO = N
    ONNX Runtime, every optimisation    GO = Y, on the CPU, CUDA or TensorRT execution provider
    OpenVINO                            GO = Y (its own graph compiler), float ops in fp32 or bf16, on the CPU;
                                        optional extra: pip install 'vinetrain[openvino]'

A provider that is not installed or fails to load the model raises `Unavailable` with the reason, which the
bench reports in that row instead of stopping. Each runner also predicts real frames with the same session, for
the row's parity and test IoU (vinetrain.bench.quality).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, get_args

import numpy as np

from vinetrain.core.errors import VinetrainError
from vinetrain.runtime.batch import frame_by_frame
from vinetrain.runtime.metadata import session_metadata
from vinetrain.runtime.model_checks import check_model
from vinetrain.runtime.predictor import load_model
from vinetrain.runtime.sessions import ORT_PROVIDERS, available_providers, ort_session

Provider = Literal["cpu", "cuda", "tensorrt"]  # ONNX Runtime's execution providers
PROVIDERS: tuple[Provider, ...] = get_args(Provider)


class Unavailable(Exception):
    """This row cannot run here; the message says why."""


@dataclass(frozen=True)
class Runner:
    provider: str  # as shown in the table: pytorch, onnxruntime-cpu, ..., openvino
    graph_optimization: str  # "Y" or "N"
    call: Callable[[], object]
    device_kind: str  # "cpu" or "cuda": which device's name and energy meter the row gets
    predict: Callable[[np.ndarray], np.ndarray]  # N x 3 x H x W frames -> probabilities, in the same session
    note: str = ""


def resolve_providers(names: Sequence[Provider | Literal["auto"]]) -> list[Provider]:
    """The providers asked for, each once (cpu,cpu: one row), `auto` standing for the CPU and every accelerator
    this machine has."""
    found: list[Provider] = ["cpu", *(p for p in PROVIDERS[1:] if ORT_PROVIDERS[p] in available_providers())] \
        if "auto" in names else []
    return list(dict.fromkeys(p for name in names for p in (found if name == "auto" else [name])))


def _check_batch(path: Path, single_batch: bool, batch: int) -> None:
    if single_batch and batch != 1:
        raise Unavailable(f"{path.name} was exported at batch 1; export it with --dynamic-batch for --batch {batch}")


def random_input(batch: int, input_size: tuple[int, int]) -> np.ndarray:
    return np.random.default_rng(0).random((batch, 3, *input_size), dtype=np.float32)


def onnxruntime_runner(path: Path, provider: str, optimize: bool, threads: int | None, batch: int,
                       input_size: tuple[int, int]) -> Runner:
    name = ORT_PROVIDERS[provider]
    installed = available_providers()
    if name not in installed:
        raise Unavailable(f"ONNX Runtime here has no {name} (installed: {', '.join(installed)}); "
                          f"{'pip install onnxruntime-gpu' if provider != 'cpu' else ''}".rstrip("; "))
    try:
        session = ort_session(path, providers=(name,), threads=threads, optimization="all" if optimize else "none")
    except VinetrainError as exc:  # a provider that cannot build this graph
        raise Unavailable(f"{name}: {exc}") from exc
    try:  # the same rule as every other command that runs a model
        check_model(session.get_inputs(), session.get_outputs(), session_metadata(session, path.name), path.name)
    except VinetrainError as exc:
        raise Unavailable(str(exc)) from exc
    model_input = session.get_inputs()[0]
    single_batch = model_input.shape[0] == 1
    _check_batch(path, single_batch, batch)
    feed = {model_input.name: random_input(batch, input_size)}

    def predict(frames: np.ndarray) -> np.ndarray:
        return frame_by_frame(lambda part: session.run(None, {model_input.name: part})[0], frames, single_batch)

    return Runner(f"onnxruntime-{provider}", "Y" if optimize else "N", lambda: session.run(None, feed),
                  "cpu" if provider == "cpu" else "cuda", predict)


def openvino_runner(path: Path, precision: str, threads: int | None, batch: int,
                    input_size: tuple[int, int]) -> Runner:
    """OpenVINO on the CPU, its float ops in `precision` (fp32 or bf16)."""
    from vinetrain.runtime.openvino_predictor import OpenVinoPredictor

    try:
        predictor = OpenVinoPredictor(path, precision, threads)
    except VinetrainError as exc:  # not installed, no bf16 here, or a graph it cannot compile
        raise Unavailable(str(exc)) from exc
    _check_batch(path, predictor.single_batch, batch)
    frames = random_input(batch, input_size)
    # oneDNN's instruction-set cap decides whether OpenVINO may use AMX (docs/benchmarks.md): say it where it is set.
    cap = os.environ.get("ONEDNN_MAX_CPU_ISA")
    return Runner("openvino-cpu", "Y", lambda: predictor.run(frames), "cpu", predictor.predict,
                  note=f"OpenVINO, float ops in {precision}{f'; ONEDNN_MAX_CPU_ISA={cap}' if cap else ''}")


def torch_runner(checkpoint: Path, threads: int | None, batch: int, device: str) -> tuple[Runner, tuple[int, int]]:
    import torch

    from vinetrain.runtime.torch_predictor import TorchPredictor

    predictor = load_model(checkpoint, device)
    assert isinstance(predictor, TorchPredictor)  # a checkpoint runs in PyTorch
    if threads is not None:
        torch.set_num_threads(threads)
    frames = torch.from_numpy(random_input(batch, predictor.input_size)).to(predictor.device)

    def call() -> object:
        with torch.inference_mode():
            result = predictor.model(frames.contiguous(memory_format=torch.channels_last))
        if predictor.device.type == "cuda":
            torch.cuda.synchronize()  # the time of the computation, not of queueing it
        return result

    return Runner("pytorch", "N", call, predictor.device.type, predictor.predict), predictor.input_size
