"""The networks behind the names of `vinetrain.model.MODEL_NAMES`."""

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
