"""ImageNet input normalisation inside the model, so callers and exported graphs take RGB in [0, 1]."""

from __future__ import annotations

import torch
from torch import nn

from vinetrain.core import paper


class ImageNetNormalize(nn.Module):
    mean: torch.Tensor  # buffers, declared for the type checker (nn.Module's attributes are otherwise untyped)
    std: torch.Tensor

    def __init__(self) -> None:
        super().__init__()
        # Not persistent: constants, not weights, so checkpoints and pretrained state dicts are unaffected.
        self.register_buffer("mean", torch.tensor(paper.IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(paper.IMAGENET_STD).view(1, 3, 1, 1), persistent=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean) / self.std
