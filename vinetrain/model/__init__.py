"""Segmentation models by name. Every model maps N x 3 x H x W images in [0, 1] to N x 1 x H x W logits.

Logits, not probabilities, so that training can use the numerically stable BCE-with-logits; everything that
needs the paper's sigmoid output (evaluation, runtime, export) applies it through `probabilities` or
`WithSigmoid`. Each model has a `backbone` whose state-dict keys, after `backbone_state_prefix()`, are
torchvision's MobileNetV3-Large `features.*` keys, and a `taps` tuple naming the layers its head reads.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial

import torch
from torch import nn

from vinetrain.core.errors import VinetrainError
from vinetrain.model.lraspp import LRASPPSegmenter
from vinetrain.model.paper import PaperSegmenter

MODELS: dict[str, Callable[[], nn.Module]] = {
    "paper": PaperSegmenter,
    "paper-fine": partial(PaperSegmenter, fine=True),
    "lraspp": LRASPPSegmenter,
}
DEFAULT_MODEL = "paper"


def build_model(name: str) -> nn.Module:
    if name not in MODELS:
        raise VinetrainError(f"unknown model {name!r}; choose one of {', '.join(MODELS)}")
    return MODELS[name]()


class WithSigmoid(nn.Module):
    """The paper's output (probabilities at input size), for inference and export."""

    def __init__(self, model: nn.Module) -> None:
        super().__init__()
        self.model = model

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(self.model(x))
