"""Lower weight precision for an exported graph: FP16 (two modes) and INT8.

FP16, `weights`: float initializers are stored as float16 and cast back to float32 inside the graph. The file
halves, and ONNX Runtime folds the casts once at load time, so a CPU runs at FP32 speed: the trade the paper's
TFLite float16 quantization makes. `full`: the graph computes in float16 (onnxconverter-common) with float32
inputs and outputs, for GPUs with fast float16; Resize (its scales must stay float32) and the final sigmoid (a
float16 sigmoid saturates at 1 - 2^-11 and moves the 0.9 threshold) stay in float32. On an x86 CPU `full` is
slower than FP32, since ONNX Runtime has few float16 CPU kernels and wraps the others in casts; `auto` picks
`weights` for the CPU and `full` for CUDA.

INT8: static quantization calibrated on real frames, by ONNX Runtime's quantization tools (`quantize_int8`) or by
NNCF (`quantize_int8_nncf`, the INT8 that is faster than FP32 in OpenVINO).
"""

from __future__ import annotations

import contextlib
import logging
import tempfile
import warnings
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Literal

import numpy as np
import onnx
from onnx import helper, numpy_helper

from vinetrain.export.graph import INPUT
from vinetrain.export.settings import Fp16Mode

# Tensors this small are constants (normalisation mean and std, resize scales, biases of the 1-class
# classifiers), not weights: halving them saves nothing and would shift the input normalisation.
MIN_FP16_ELEMENTS = 16
FP32_OPS_IN_FULL_FP16 = ("Resize", "Sigmoid")


@contextlib.contextmanager
def _quiet() -> Iterator[None]:
    """The converters' warnings and root-logger advice, which vinetrain's own checks replace."""
    root = logging.getLogger()
    level = root.level
    root.setLevel(logging.ERROR)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            yield
    finally:
        root.setLevel(level)


def resolve_fp16_mode(mode: Fp16Mode, device: str) -> Literal["weights", "full"]:
    if mode == "auto":
        return "full" if device.startswith("cuda") else "weights"
    return mode


def fp16_weights(model: onnx.ModelProto) -> onnx.ModelProto:
    """Float initializers stored as float16, each followed by a Cast to float32 under its original name."""
    graph = model.graph
    casts, kept = [], []
    for initializer in graph.initializer:
        if initializer.data_type != onnx.TensorProto.FLOAT or int(np.prod(initializer.dims)) < MIN_FP16_ELEMENTS:
            kept.append(initializer)
            continue
        half_name = f"{initializer.name}__fp16"
        half = numpy_helper.from_array(numpy_helper.to_array(initializer).astype(np.float16), half_name)
        kept.append(half)
        casts.append(helper.make_node("Cast", [half_name], [initializer.name], to=onnx.TensorProto.FLOAT,
                                      name=f"{initializer.name}__to_fp32"))
    del graph.initializer[:]
    graph.initializer.extend(kept)
    nodes = casts + list(graph.node)  # casts first: the graph stays topologically sorted
    del graph.node[:]
    graph.node.extend(nodes)
    onnx.checker.check_model(model)
    return model


def fp16_full(model: onnx.ModelProto) -> onnx.ModelProto:
    from onnxconverter_common import float16

    block = list(float16.DEFAULT_OP_BLOCK_LIST) + [op for op in FP32_OPS_IN_FULL_FP16
                                                   if op not in float16.DEFAULT_OP_BLOCK_LIST]
    with _quiet():  # it warns about values it clamps to the float16 range, which the parity check measures
        converted = float16.convert_float_to_float16(model, keep_io_types=True, op_block_list=block)
    onnx.checker.check_model(converted)
    return converted


class _Frames:
    """ONNX Runtime's CalibrationDataReader protocol over an N x 3 x H x W array, one frame per call."""

    def __init__(self, frames: np.ndarray) -> None:
        self._iterator: Iterator[np.ndarray] = iter(frames)

    def get_next(self) -> dict[str, np.ndarray] | None:
        frame = next(self._iterator, None)
        return None if frame is None else {INPUT: frame[None].astype(np.float32)}


def quantize_int8(model: onnx.ModelProto, calibration: np.ndarray, per_channel: bool = True,
                  op_types: Sequence[str] | None = None) -> onnx.ModelProto:
    """Static INT8 quantization, calibrated on `calibration` frames (N x 3 x H x W in [0, 1]).

    QDQ format (QuantizeLinear / DequantizeLinear pairs around each quantized op), per-channel int8 weights,
    uint8 activations, min-max calibration: the portable form that ONNX Runtime, OpenVINO and TensorRT all turn
    into int8 kernels. On an x86 CPU, ONNX Runtime runs this network's INT8 graph no faster than its FP32 one
    (docs/export.md): the hard-swish activations of MobileNetV3 have no int8 kernel, so every one of them
    costs a dequantize and a quantize, which eats what the int8 convolutions gain. QOperator format, U8U8
    weights and quantizing only the convolutions were measured too, and were slower still (`per_channel` and
    `op_types`, the op types quantized (None: all ONNX Runtime can), are there for scripts/bench_int8.py).

    Weights keep 7 bits (`reduce_range`): on x86 CPUs without VNNI (AVX2, AVX-512 without VNNI) ONNX Runtime's
    u8 x s8 kernels sum pairs of products in saturating 16-bit registers (VPMADDUBSW), so full 8-bit weights can
    overflow there and the file computes other masks than on the CPU it was checked on (measured on an AMD Zen 3:
    parity mask IoU 0.971 with 8 bits, 0.985 with 7). Per-channel scales make the lost bit cheap on every CPU.
    """
    from onnxruntime.quantization import CalibrationMethod, QuantFormat, QuantType, quantize_static

    with tempfile.TemporaryDirectory(prefix="vinetrain-int8-") as folder, _quiet():
        source, target = Path(folder) / "fp32.onnx", Path(folder) / "int8.onnx"
        onnx.save(model, str(source))
        quantize_static(str(source), str(target), _Frames(calibration), quant_format=QuantFormat.QDQ,
                        per_channel=per_channel, activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8,
                        calibrate_method=CalibrationMethod.MinMax, reduce_range=True,
                        op_types_to_quantize=list(op_types) if op_types is not None else None)
        quantized = onnx.load(str(target))
    onnx.checker.check_model(quantized)
    return quantized


def quantize_int8_nncf(model: onnx.ModelProto, calibration: np.ndarray) -> onnx.ModelProto:
    """Static INT8 quantization by NNCF's post-training quantization, calibrated on `calibration` frames.

    Still a QDQ ONNX file, which ONNX Runtime runs too, but with the quantizers where NNCF's hardware model of
    OpenVINO's CPU plugin puts them (its performance preset: symmetric int8 activations and per-channel weights)
    and NNCF's bias correction. In OpenVINO, with the HSigmoid rewrite of vinetrain.runtime.openvino_model, it
    is the INT8 that beats FP32 (docs/benchmarks.md).

    NNCF's overflow fix on every layer, not only the first (its default): weights in 7 bits, for the reason given
    in `quantize_int8`. OpenVINO's int8 kernels on CPUs without VNNI saturate 16-bit sums the same way; with the
    default the file passed its parity check on a Xeon with AMX and missed it on an AVX2-only AMD Zen 3 (mask IoU
    0.954 < 0.97), with the fix on every layer it passes there (0.979).
    """
    import nncf
    from nncf.quantization.advanced_parameters import AdvancedQuantizationParameters, OverflowFix

    frames = nncf.Dataset(list(calibration), lambda frame: {INPUT: frame[None].astype(np.float32)})
    with _quiet():
        quantized = nncf.quantize(model, frames, subset_size=len(calibration),
                                  advanced_parameters=AdvancedQuantizationParameters(overflow_fix=OverflowFix.ENABLE))
    onnx.checker.check_model(quantized)
    return quantized
