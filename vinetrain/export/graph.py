"""The inference graph: a checkpoint traced to ONNX, ONNX Runtime's portable optimisations, onnxslim.

The graph takes RGB float32 N x 3 x H x W in [0, 1] (ImageNet normalisation is inside the model, as in
training) and returns the sigmoid probabilities N x 1 x H x W, the paper's output.
"""

from __future__ import annotations

import io
import tempfile
import warnings
from pathlib import Path

import onnx
import torch
from torch import nn

from vinetrain.export.settings import check_opset
from vinetrain.model.registry import WithSigmoid
from vinetrain.runtime.sessions import ort_session

INPUT, OUTPUT = "images", "probabilities"


def to_onnx(model: nn.Module, input_size: tuple[int, int], opset: int, dynamic_batch: bool) -> onnx.ModelProto:
    """Trace `model` (logits) with its sigmoid at batch 1; BatchNorm is folded into the convs."""
    check_opset(opset)
    graph = WithSigmoid(model).eval().cpu()
    example = torch.rand(1, 3, *input_size)
    buffer = io.BytesIO()
    axes = {INPUT: {0: "batch"}, OUTPUT: {0: "batch"}} if dynamic_batch else None
    with warnings.catch_warnings():
        # The TorchScript exporter announces its deprecation and warns that the traced sizes are constants, which
        # is what an export at a fixed input size wants.
        warnings.simplefilter("ignore")
        # A file-like object is one of the targets torch.onnx.export documents; its annotation names paths only.
        torch.onnx.export(graph, (example,), buffer, dynamo=False,  # type: ignore[arg-type]
                          opset_version=opset, input_names=[INPUT], output_names=[OUTPUT], dynamic_axes=axes,
                          do_constant_folding=True)
    exported = onnx.load_from_string(buffer.getvalue())
    onnx.checker.check_model(exported)
    return exported


def optimize(model: onnx.ModelProto) -> onnx.ModelProto:
    """ONNX Runtime's basic (portable) graph optimisations, saved offline: constant folding, redundant nodes
    removed, Conv+Add/Mul/BatchNorm fused. The extended and layout levels are left to the runtime of each
    device, since their fused ops exist only in ONNX Runtime's CPU or CUDA builds."""
    with tempfile.TemporaryDirectory(prefix="vinetrain-optimize-") as folder:
        source, target = Path(folder) / "in.onnx", Path(folder) / "out.onnx"
        onnx.save(model, str(source))
        ort_session(source, optimization="basic", optimized_path=target)
        optimized = onnx.load(str(target))
    onnx.checker.check_model(optimized)
    return optimized


def simplify(model: onnx.ModelProto) -> onnx.ModelProto:
    import onnxslim

    simplified = onnxslim.slim(model)
    onnx.checker.check_model(simplified)
    return simplified
