"""ONNX files compiled by OpenVINO for the CPU, built in this one place (as `sessions.py` does for ONNX Runtime):
the compute precision, threads, and the one graph rewrite OpenVINO needs for this network.

    compile_openvino(path, "fp32" | "bf16", threads) -> an openvino.CompiledModel

The rewrite: MobileNetV3's hard-sigmoid arrives from ONNX as HardSigmoid(alpha=1/6, beta=0.5), for which
OpenVINO's CPU plugin has only a reference kernel on the plain layout, so each of the 19 costs a layout reorder
before and after it and none fuses into its convolution. As HSigmoid, the same function, it is a JIT element-wise
op that fuses with its neighbours into the convolutions, int8 ones included: FP32 runs in 0.69x the time, and
NNCF's INT8 in 0.54x that FP32 instead of 0.78x (scripts/bench_int8.py, per-op profile in docs/benchmarks.md).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from vinetrain.core.errors import VinetrainError

INSTALL = "pip install 'vinetrain[openvino]'"
# vinetrain's compute names -> OpenVINO's INFERENCE_PRECISION_HINT
PRECISION_HINTS = {"fp32": "f32", "bf16": "bf16"}
HARD_SIGMOID = (1 / 6, 0.5)  # alpha, beta of PyTorch's hardsigmoid, the one HSigmoid computes


def import_openvino() -> Any:
    try:
        import openvino
    except ImportError as exc:
        raise VinetrainError(f"OpenVINO is not installed: {INSTALL}") from exc
    return openvino


def bf16_problem(core: Any) -> str | None:
    """Why this CPU cannot compute in bf16 (None: it can), in OpenVINO's own words of what the CPU offers."""
    capabilities = core.get_property("CPU", "OPTIMIZATION_CAPABILITIES")
    if "BF16" in capabilities:
        return None
    return (f"this CPU has no bf16 instructions (AMX-BF16 or AVX512-BF16; OpenVINO finds {', '.join(capabilities)}),"
            " where OpenVINO would compute in f32 instead")


def _constant(value: Any) -> float | None:
    node = value.get_node()
    if node.get_type_name() != "Constant":
        return None
    data = node.get_data()
    return float(data.item()) if data.size == 1 else None


def hard_sigmoids_as_hsigmoid(model: Any) -> int:
    """Replace each HardSigmoid(1/6, 0.5) of `model` (an openvino.Model) by HSigmoid; returns how many."""
    from openvino import opset13

    replaced = 0
    for op in model.get_ops():
        if op.get_type_name() != "HardSigmoid":
            continue
        alpha, beta = _constant(op.input_value(1)), _constant(op.input_value(2))
        if alpha is None or beta is None or abs(alpha - HARD_SIGMOID[0]) > 1e-6 or abs(beta - HARD_SIGMOID[1]) > 1e-6:
            continue
        exact = opset13.hsigmoid(op.input_value(0))
        exact.set_friendly_name(op.get_friendly_name())
        op.output(0).replace(exact.output(0))
        replaced += 1
    if replaced:
        model.validate_nodes_and_infer_types()
    return replaced


def compile_openvino(path: str | Path, precision: str = "fp32", threads: int | None = None, rewrite: bool = True,
                     profile: bool = False) -> Any:
    """The ONNX file `path` compiled for OpenVINO's CPU plugin, its float ops computed in `precision` (fp32 or
    bf16; an int8 file's quantized ops run in int8 either way), at batch-1 latency. `rewrite=False` leaves out
    the HSigmoid rewrite and `profile` turns on OpenVINO's per-op counters (both for scripts/bench_int8.py)."""
    openvino = import_openvino()
    core = openvino.Core()
    if precision == "bf16" and (problem := bf16_problem(core)):
        raise VinetrainError(f"OpenVINO bf16: {problem}; use the fp32 runtime (--runtime openvino)")
    try:
        model = core.read_model(str(path))
        if rewrite:
            hard_sigmoids_as_hsigmoid(model)
        config = {"PERFORMANCE_HINT": "LATENCY", "INFERENCE_PRECISION_HINT": PRECISION_HINTS[precision],
                  "PERF_COUNT": profile}
        if threads is not None:
            config["INFERENCE_NUM_THREADS"] = threads
        return core.compile_model(model, "CPU", config)
    except Exception as exc:  # OpenVINO raises its own untyped errors for graphs it cannot read or compile
        reason = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:200]
        raise VinetrainError(f"{Path(path).name}: OpenVINO cannot compile it ({reason})") from exc
