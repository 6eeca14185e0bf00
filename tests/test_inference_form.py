"""The exported form of the network (vinetrain.export.inference): the same function, in fewer and faster ops."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from hypothesis import given, settings
from hypothesis import strategies as st

from vinetrain.export.graph import to_onnx
from vinetrain.export.inference import SubtractMean, inference_form
from vinetrain.model.registry import build_model
from vinetrain.model.upsample import MatrixBilinear, bilinear_matrix


def test_bilinear_matrix_by_hand():
    # 2 -> 4, half-pixel rule: sources -0.25 (clamped to 0), 0.25, 0.75, 1.25 (right neighbour clamped to 1).
    expected = [[1.0, 0.0], [0.75, 0.25], [0.25, 0.75], [0.0, 1.0]]
    np.testing.assert_allclose(bilinear_matrix(2, 4).numpy(), expected)


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 40), st.integers(1, 40), st.integers(1, 60), st.integers(1, 60))
def test_matrix_form_is_pytorch_bilinear(height, width, out_height, out_width):
    x = torch.randn(2, 3, height, width, generator=torch.Generator().manual_seed(height * 97 + width))
    expected = F.interpolate(x, size=(out_height, out_width), mode="bilinear", align_corners=False)
    # PyTorch computes the source coordinates in float32, these weights are float64 rounded once: 1e-5 apart.
    torch.testing.assert_close(MatrixBilinear()(x, (out_height, out_width)), expected, rtol=1e-4, atol=1e-4)


def _randomised(name: str) -> torch.nn.Module:
    torch.manual_seed(0)
    model = build_model(name).eval()
    for module in model.modules():  # BatchNorm statistics away from (0, 1), so folding cannot hide behind them
        if isinstance(module, torch.nn.BatchNorm2d):
            module.running_mean.uniform_(-0.2, 0.2)
            module.running_var.uniform_(0.5, 2.0)
    return model


@pytest.mark.parametrize("name", ["paper", "paper-fine", "lraspp"])
def test_inference_form_computes_the_same_function(name):
    model = _randomised(name)
    form = inference_form(model)
    assert isinstance(form.normalize, SubtractMean)
    images = torch.rand(2, 3, 224, 224, generator=torch.Generator().manual_seed(1))
    with torch.no_grad():
        torch.testing.assert_close(form(images), model(images), rtol=1e-4, atol=1e-4)
    # The model itself is untouched.
    assert type(model.normalize).__name__ == "ImageNetNormalize"


def test_exported_paper_network_has_no_resize_and_no_division():
    exported = to_onnx(inference_form(_randomised("paper")), (224, 224), 17, dynamic_batch=False)
    ops = {node.op_type for node in exported.graph.node}
    assert "Resize" not in ops and "Div" not in ops
    assert "MatMul" in ops and "Sub" in ops
