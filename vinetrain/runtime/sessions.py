"""ONNX Runtime sessions, built in this one place: execution providers, threads and graph optimisation.

Every part of vinetrain that runs an ONNX file (inference, parity, latency, the benchmark, the offline graph
optimisation of `export`) asks for its session here, so a provider or threading rule is set once.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from vinetrain.core.errors import VinetrainError

# vinetrain's provider names -> ONNX Runtime's
ORT_PROVIDERS = {"cpu": "CPUExecutionProvider", "cuda": "CUDAExecutionProvider",
                 "tensorrt": "TensorrtExecutionProvider"}
Optimization = Literal["all", "basic", "none"]


def available_providers() -> list[str]:
    """ONNX Runtime's names of the execution providers this installation has."""
    import onnxruntime

    return onnxruntime.get_available_providers()


def onnx_providers(device: str) -> tuple[str | tuple[str, dict], ...]:
    """The providers for `--device` (vinetrain.core.device's names): `auto` takes CUDA when this ONNX Runtime
    has it, `cuda[:N]` insists on it; the CPU provider always closes the list, for the ops CUDA lacks."""
    if device == "cpu":
        return ("CPUExecutionProvider",)
    has_cuda = ORT_PROVIDERS["cuda"] in available_providers()
    if device == "auto":
        return (ORT_PROVIDERS["cuda"], "CPUExecutionProvider") if has_cuda else ("CPUExecutionProvider",)
    if not has_cuda:
        raise VinetrainError(f"--device {device}: this ONNX Runtime has no CUDA provider (install onnxruntime-gpu, "
                             "or use --device cpu or auto)")
    index = int(device.partition(":")[2] or 0)
    return ((ORT_PROVIDERS["cuda"], {"device_id": index}), "CPUExecutionProvider")


def ort_session(model: str | Path | bytes, *, providers: tuple[str | tuple[str, dict], ...] = ("CPUExecutionProvider",),
                threads: int | None = None, optimization: Optimization = "all",
                optimized_path: str | Path | None = None, profile_prefix: str | Path | None = None):
    """An ONNX Runtime session of a file or a serialized model.

    `threads`: intra-op threads (None: ONNX Runtime's default, one per core). `optimization`: every graph
    optimisation, the portable basic ones, or none. `optimized_path`: where ONNX Runtime saves the optimised graph.
    `profile_prefix`: turn on ONNX Runtime's per-op profiler, writing PREFIX_<time>.json at `end_profiling()`.
    A model ONNX Runtime cannot load raises VinetrainError naming it and the first line of ONNX Runtime's reason.
    """
    import onnxruntime

    levels = {"all": onnxruntime.GraphOptimizationLevel.ORT_ENABLE_ALL,
              "basic": onnxruntime.GraphOptimizationLevel.ORT_ENABLE_BASIC,
              "none": onnxruntime.GraphOptimizationLevel.ORT_DISABLE_ALL}
    options = onnxruntime.SessionOptions()
    options.graph_optimization_level = levels[optimization]
    if threads is not None:
        options.intra_op_num_threads = threads
    if optimized_path is not None:
        options.optimized_model_filepath = str(optimized_path)
    if profile_prefix is not None:
        options.enable_profiling = True
        options.profile_file_prefix = str(profile_prefix)
    source = model if isinstance(model, bytes) else str(model)
    try:
        return onnxruntime.InferenceSession(source, options, providers=list(providers))
    except Exception as exc:  # onnxruntime raises its own untyped errors for files it cannot load
        name = "the model" if isinstance(model, bytes) else Path(model).name
        reason = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:200]
        raise VinetrainError(f"{name}: ONNX Runtime cannot load it ({reason})") from exc
