"""torchvision's Lite R-ASPP on MobileNetV3-Large with one class: the reference head to compare the paper's with."""

from __future__ import annotations

import torch
from torch import nn
from torchvision.models.segmentation import lraspp_mobilenet_v3_large

from vinetrain.model.normalize import ImageNetNormalize


class LRASPPSegmenter(nn.Module):
    """Input N x 3 x H x W in [0, 1] (normalised inside for the ImageNet backbone); output N x 1 x H x W logits."""

    # torchvision taps the dilated backbone's block-4 output (1/8, 40 ch) and its last conv (1/16, 960 ch).
    taps = ("features[4]", "features[16]")

    def __init__(self) -> None:
        super().__init__()
        self.normalize = ImageNetNormalize()
        self.net = lraspp_mobilenet_v3_large(num_classes=1, weights=None, weights_backbone=None)
        self.backbone = self.net.backbone

    def backbone_state_prefix(self) -> str:
        # IntermediateLayerGetter keeps the `features` indices as its own child names.
        return "net.backbone."

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(self.normalize(x))["out"]
