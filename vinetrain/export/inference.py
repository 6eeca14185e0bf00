"""The network as it is exported: the same function as the trained model, in the form that runs fastest.

Two exact rewrites (the parity check compares the export with the unchanged model, vinetrain.export.parity):
- the head's bilinear upsampling as two small matrix products (vinetrain.model.upsample), which ONNX Runtime's
  GEMM kernels run faster than its Resize op, most of all for the last, 224 x 224 one;
- the division by the ImageNet standard deviation folded into the first convolution's weights. A convolution is
  linear in each input channel, and zero padding of (x - mean) / std is zero padding of x - mean, so only the
  subtraction stays. (The subtraction itself cannot be folded exactly: at the borders the padding would differ.)
"""

from __future__ import annotations

import copy

import torch
from torch import nn

from vinetrain.model.normalize import ImageNetNormalize
from vinetrain.model.upsample import Bilinear, MatrixBilinear


class SubtractMean(nn.Module):
    mean: torch.Tensor  # a buffer

    def __init__(self, mean: torch.Tensor) -> None:
        super().__init__()
        self.register_buffer("mean", mean.clone(), persistent=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x - self.mean


def inference_form(model: nn.Module) -> nn.Module:
    """A copy of `model` (eval mode) with the rewrites above applied wherever the model has the parts."""
    form = copy.deepcopy(model).eval()
    for module in form.modules():
        for name, child in module.named_children():
            if isinstance(child, Bilinear):
                setattr(module, name, MatrixBilinear())
    normalize = getattr(form, "normalize", None)
    if isinstance(normalize, ImageNetNormalize):
        first = next((m for m in form.get_submodule("backbone").modules() if isinstance(m, nn.Conv2d)), None)
        if first is not None and first.in_channels == 3 and first.groups == 1:
            with torch.no_grad():
                first.weight /= normalize.std.view(1, 3, 1, 1)
            form.normalize = SubtractMean(normalize.mean)
    return form
