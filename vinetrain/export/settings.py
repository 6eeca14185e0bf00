"""Settings of `vinetrain export` (and of the exports `bench` makes of a checkpoint), with the opset range and
FP16 modes they are checked against: here, apart from the exporter, so the CLI reads them without torch or onnx."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from vinetrain.core.config import at_least, check_choices, setting
from vinetrain.core.errors import VinetrainError

MIN_OPSET = 13  # Resize with sizes, the form the head's bilinear upsampling needs
MAX_OPSET = 20  # the newest the TorchScript exporter writes in this torch
Fp16Mode = Literal["weights", "full", "auto"]  # the one declaration of the choice (vinetrain.export.precision)


def check_opset(opset: int) -> None:
    if not MIN_OPSET <= opset <= MAX_OPSET:
        raise VinetrainError(f"--opset {opset}: choose between {MIN_OPSET} and {MAX_OPSET}")


SOURCE = "export settings"


@dataclass(frozen=True)
class ExportSettings:
    fp16: bool = setting(False, "Store the weights in float16 (see --fp16-mode).")
    fp16_mode: Fp16Mode = setting(
        "auto", "weights: float16 storage, float32 compute (a CPU runs at FP32 speed, the file halves); full: "
        "float16 compute for GPUs; auto: weights for --target cpu, full for cuda.")
    int8: bool = setting(False, "Static INT8 quantization calibrated on --data frames (beyond the paper).")
    quantizer: Literal["onnxruntime", "nncf"] = setting(
        "onnxruntime", "Who quantizes --int8: onnxruntime (QDQ, no faster than FP32 on a CPU) or nncf (NNCF's "
        "post-training quantization: faster than FP32 in OpenVINO, --runtime openvino; pip install "
        "'vinetrain[openvino]').")
    opset: int = setting(17, f"ONNX opset ({MIN_OPSET}-{MAX_OPSET}).")
    dynamic_batch: bool = setting(False, "A variable batch dimension instead of batch 1.")
    optimize: bool = setting(True, "Save ONNX Runtime's portable (basic) graph optimisations in the file.")
    simplify: bool = setting(False, "Simplify the graph with onnxslim.")
    target: Literal["cpu", "cuda"] = setting("cpu", "Device the file is for (chooses the FP16 mode under auto).")
    frames: int = setting(32, "Frames for the parity check and the INT8 calibration.")

    def __post_init__(self) -> None:
        if self.fp16 and self.int8:
            raise VinetrainError(f"{SOURCE}: choose --fp16 or --int8, not both")
        check_choices(SOURCE, self)
        if self.quantizer != "onnxruntime" and not self.int8:
            raise VinetrainError(f"{SOURCE}: quantizer = {self.quantizer!r} quantizes INT8 exports; add --int8")
        check_opset(self.opset)
        at_least(SOURCE, "frames", self.frames, 1)

    @property
    def precision(self) -> str:
        return "int8" if self.int8 else "fp16" if self.fp16 else "fp32"
