"""The ways `vinetrain bench` runs a model: one callable per row, built before any timing starts.

    PyTorch eager                       GO = N (the checkpoint's network, no graph compilation)
    ONNX Runtime, no optimisation       GO = N
    ONNX Runtime, every optimisation    GO = Y, on the CPU, CUDA or TensorRT execution provider
    OpenVINO                            GO = Y (its own graph compiler), optional extra: pip install openvino

A provider that is not installed or fails to load the model raises `Unavailable` with the reason, which the
bench reports in that row instead of stopping.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vinetrain.core.errors import VinetrainError
from vinetrain.runtime.metadata import session_metadata
from vinetrain.runtime.model_checks import check_model
from vinetrain.runtime.sessions import ORT_PROVIDERS, available_providers, ort_session

PROVIDERS = ("cpu", "cuda", "tensorrt", "openvino")


class Unavailable(Exception):
    """This row cannot run here; the message says why."""


@dataclass(frozen=True)
class Runner:
    provider: str  # as shown in the table: pytorch, onnxruntime-cpu, ..., openvino
    graph_optimization: str  # "Y" or "N"
    call: Callable[[], object]
    device_kind: str  # "cpu" or "cuda": which device's name and energy meter the row gets
    note: str = ""


def parse_providers(text: str) -> list[str]:
    """'auto' or a comma-separated list of PROVIDERS; auto: the CPU and every accelerator this machine has."""
    if text == "auto":
        return ["cpu", *(name for name in ("cuda", "tensorrt") if ORT_PROVIDERS[name] in available_providers()),
                *(["openvino"] if _has_openvino() else [])]
    names = list(dict.fromkeys(name.strip() for name in text.split(",") if name.strip()))  # cpu,cpu: one row
    unknown = [name for name in names if name not in PROVIDERS]
    if unknown or not names:
        raise VinetrainError(f"--providers {text!r}: unknown provider(s) {', '.join(unknown) or '(none given)'}; "
                             f"choose auto or from {', '.join(PROVIDERS)}")
    return names


def _has_openvino() -> bool:
    try:
        import openvino  # noqa: F401
    except ImportError:
        return False
    return True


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
    if model_input.shape[0] == 1 and batch != 1:
        raise Unavailable(f"{path.name} was exported at batch 1; export it with --dynamic-batch for --batch {batch}")
    feed = {model_input.name: random_input(batch, input_size)}
    return Runner(f"onnxruntime-{provider}", "Y" if optimize else "N", lambda: session.run(None, feed),
                  "cpu" if provider == "cpu" else "cuda")


def openvino_runner(path: Path, threads: int | None, batch: int, input_size: tuple[int, int]) -> Runner:
    try:
        import openvino
    except ImportError as exc:
        raise Unavailable("OpenVINO is not installed (pip install openvino, or the vinetrain[openvino] extra)") \
            from exc
    core = openvino.Core()
    config = {"PERFORMANCE_HINT": "LATENCY"}
    if threads is not None:
        config["INFERENCE_NUM_THREADS"] = threads
    try:
        compiled = core.compile_model(str(path), "CPU", config)
    except Exception as exc:  # OpenVINO's own error types
        raise Unavailable(f"OpenVINO cannot compile {path.name}: {str(exc).strip().splitlines()[0][:160]}") from exc
    request = compiled.create_infer_request()
    frames = random_input(batch, input_size)
    hint = compiled.get_property("INFERENCE_PRECISION_HINT")
    compute = hint.get_type_name() if hasattr(hint, "get_type_name") else str(hint)
    return Runner("openvino-cpu", "Y", lambda: request.infer({0: frames}, share_inputs=True), "cpu",
                  note=f"OpenVINO computes in {compute} on this CPU")


def torch_runner(checkpoint: Path, threads: int | None, batch: int, device: str) -> tuple[Runner, tuple[int, int]]:
    import torch

    from vinetrain.runtime.predictor import load_model

    predictor = load_model(checkpoint, device)
    if threads is not None:
        torch.set_num_threads(threads)
    frames = torch.from_numpy(random_input(batch, predictor.input_size)).to(predictor.device)

    def call() -> object:
        with torch.inference_mode():
            result = predictor.model(frames.contiguous(memory_format=torch.channels_last))
        if predictor.device.type == "cuda":
            torch.cuda.synchronize()  # the time of the computation, not of queueing it
        return result

    return Runner("pytorch", "N", call, predictor.device.type), predictor.input_size
