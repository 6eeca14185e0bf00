"""ONNX files as Predictors in OpenVINO (`--runtime openvino` or `openvino-bf16`; `pip install 'vinetrain[openvino]'`).

The same checks and metadata as ONNX Runtime's OnnxPredictor: the file's inputs and outputs must fit the pipeline
(vinetrain.runtime.model_checks), and its vinetrain metadata gives the input size, threshold and precision
(read through ONNX Runtime, a core dependency: OpenVINO does not keep ONNX metadata).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vinetrain.runtime.batch import as_batch, frame_by_frame
from vinetrain.runtime.metadata import onnx_threshold, session_metadata, warn_foreign
from vinetrain.runtime.model_checks import check_model
from vinetrain.runtime.openvino_model import compile_openvino
from vinetrain.runtime.sessions import ort_session

# OpenVINO's element types -> ONNX Runtime's type names, which model_checks speaks
TYPE_NAMES = {"f32": "tensor(float)", "f16": "tensor(float16)", "f64": "tensor(double)"}


@dataclass(frozen=True)
class _Port:
    """An OpenVINO input or output as model_checks' Declared protocol (ONNX Runtime's NodeArg)."""

    name: str
    type: str
    shape: list[int | None]


def _port(port: Any) -> _Port:
    kind = port.get_element_type().get_type_name()
    shape = [dim.get_length() if dim.is_static else None for dim in port.get_partial_shape()]
    return _Port(port.any_name, TYPE_NAMES.get(kind, f"tensor({kind})"), shape)


class OpenVinoPredictor:
    def __init__(self, path: Path, precision: str = "fp32", threads: int | None = None) -> None:
        self.metadata = session_metadata(ort_session(path, optimization="none"), str(path))
        self.compiled = compile_openvino(path, precision, threads)
        fit = check_model([_port(p) for p in self.compiled.inputs], [_port(p) for p in self.compiled.outputs],
                          self.metadata, str(path))
        self.single_batch = fit.single_batch
        self.input_size = fit.input_size
        self.threshold = onnx_threshold(self.metadata)
        warn_foreign(self.metadata, str(path), self.input_size)
        self.precision = self.metadata.get("precision", "fp32")
        self.compute = precision
        self.name = f"openvino-{precision}:{path.name}"
        self.request = self.compiled.create_infer_request()

    def run(self, batch: np.ndarray) -> np.ndarray:
        # infer() returns views of the request's own buffers, which the next call overwrites.
        return self.request.infer({0: batch}, share_inputs=True)[0].copy()

    def predict(self, images: Any) -> np.ndarray:
        return frame_by_frame(self.run, as_batch(images), self.single_batch)
