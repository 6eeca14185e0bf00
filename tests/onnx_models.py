"""Small ONNX segmenters built with the onnx helper API, right and wrong for the pipeline, in milliseconds.

Each is a 1 x 1 convolution and a sigmoid, so it runs; only its input layout, channel counts or metadata differ.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

Dim = int | str  # a fixed size or a symbolic one


def conv_model(path: Path, input_shape: tuple[Dim, ...] = (1, 3, 32, 32), out_channels: int = 1,
               nhwc: bool = False, stride: int = 1, metadata: dict | None = None) -> Path:
    """Write the model to `path`. `nhwc`: `input_shape` is N x H x W x C and a Transpose makes it channels first,
    as a channels-last model of another tool does; `stride` > 1: the output is smaller than the input (a fixed
    size is divided by it); `metadata`: the vinetrain JSON to store, if any."""
    shape = list(input_shape)
    batch, channels, height, width = (shape[0], shape[3], shape[1], shape[2]) if nhwc else shape
    out_shape = [batch, out_channels, *(d // stride if isinstance(d, int) else d for d in (height, width))]
    weight = numpy_helper.from_array(np.full((out_channels, channels, 1, 1), 0.5, np.float32), "weight")
    nodes = [helper.make_node("Transpose", ["input"], ["nchw"], perm=[0, 3, 1, 2])] if nhwc else []
    nodes += [helper.make_node("Conv", ["nchw" if nhwc else "input", "weight"], ["logits"], strides=[stride] * 2),
              helper.make_node("Sigmoid", ["logits"], ["output"])]
    graph = helper.make_graph(
        nodes, "segmenter", [helper.make_tensor_value_info("input", TensorProto.FLOAT, shape)],
        [helper.make_tensor_value_info("output", TensorProto.FLOAT, out_shape)],
        initializer=[weight])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)], ir_version=9)
    if metadata is not None:
        helper.set_model_props(model, {"vinetrain": json.dumps(metadata)})
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return path
