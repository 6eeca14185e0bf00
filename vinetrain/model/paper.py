"""The paper's segmenter: MobileNetV3-Large cut after its 1/16 tap, with the Lite R-ASPP variant of docs/paper.md.

Taps (the expansion activations the authors' Keras code names 'activation_15' and 'activation_29'):
    low  = features[7].block[0]   1/8,  240 channels (28x28 at 224x224)
    high = features[13].block[0]  1/16, 672 channels (14x14 at 224x224)
Everything after `high` (the depthwise conv of block 13 onward, the last conv and the classifier) cannot reach the
output, so it is removed: the backbone keeps torchvision's `features` indices, which lets ImageNet weights load by
name.

The head's 1x1 convs have biases, as Keras' Conv2D does by default; with them the parameter count is exactly the
1,042,010 docs/paper.md reports (torchvision counts BatchNorm running statistics as buffers, not parameters).

`fine=True` (model `paper-fine`, a deviation from the paper) adds one more branch of the same kind as branch 3: a
1-class 1x1 conv on the 1/4 expansion activation, features[4].block[0] (72 channels, 56x56 at 224x224), summed
after a x2 upsampling, so that the mask is upsampled x4 instead of x8. The paper's 1/8 output cannot draw leaf gaps
finer than its 8-pixel cells: on the synthetic vineyards, even logits fitted pixel by pixel to the true masks reach
only 95.3-97.2% pixel accuracy through a x8 upsampling, against 97.7-98.7% through x4
(scripts/mask_resolution.py). The branch costs 73 parameters and 0.23 M multiply-adds, and no backbone layer.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn
from torchvision.models import mobilenet_v3_large

from vinetrain.core import paper
from vinetrain.model.normalize import ImageNetNormalize
from vinetrain.model.upsample import Bilinear

FINE_TAP = "features[4].block[0]"
LOW_TAP = "features[7].block[0]"
HIGH_TAP = "features[13].block[0]"
_FINE_BLOCK, _LOW_BLOCK, _HIGH_BLOCK = 4, 7, 13


def pool_geometry(height: int, width: int) -> tuple[tuple[int, int], tuple[int, int]]:
    """Kernel and stride of branch 2's average pooling for a 1/16 feature map of `height` x `width`.

    The paper fixes kernel 12x12 and strides (4, 5) for the 14x14 map of a 224x224 input. Other sizes scale both
    with the map, rounding to whole pixels (kernel at most the map, everything at least 1), so the 224x224 case is
    exactly the paper's and the pooled context covers the same share of the image at any size.
    """
    reference = paper.INPUT_SIZE // 16
    sizes = (height, width)
    kernel = tuple(min(n, max(1, round(k * n / reference))) for k, n in zip(paper.POOL_KERNEL, sizes, strict=True))
    stride = tuple(max(1, round(s * size / reference)) for s, size in zip(paper.POOL_STRIDE, sizes, strict=True))
    return kernel, stride  # type: ignore[return-value]


class PaperBackbone(nn.Module):
    """torchvision's MobileNetV3-Large `features`, truncated after the 1/16 tap; returns the expansion activations
    of `tap_blocks` and the 1/16 tap, finest first."""

    def __init__(self, tap_blocks: tuple[int, ...] = (_LOW_BLOCK,)) -> None:
        super().__init__()
        features = mobilenet_v3_large(weights=None).features
        features[_HIGH_BLOCK].block = features[_HIGH_BLOCK].block[:1]
        self.features = features[: _HIGH_BLOCK + 1]
        self.tap_blocks = tap_blocks
        self.tap_channels = tuple(features[index].block[0].out_channels for index in tap_blocks)
        self.high_channels = features[_HIGH_BLOCK].block[0].out_channels

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, ...]:
        taps = []
        for index, layer in enumerate(self.features):
            if index in self.tap_blocks:
                # Blocks 4 and 7 have stride 2 and no residual, so they split cleanly after their expansion.
                taps.append(layer.block[0](x))
                x = layer.block[1:](taps[-1])
            else:
                x = layer(x)
        return (*taps, x)


class PaperHead(nn.Module):
    def __init__(self, low_channels: int, high_channels: int, inter_channels: int = 128,
                 dropout: float = paper.DROPOUT, fine_channels: int | None = None) -> None:
        super().__init__()
        self.cbr = nn.Sequential(
            nn.Conv2d(high_channels, inter_channels, 1),
            nn.BatchNorm2d(inter_channels),
            nn.ReLU(inplace=True),
        )
        self.scale = nn.Conv2d(high_channels, inter_channels, 1)
        # Dropout on the gated 1/16 features, just before their classifier: the head is where the parameters
        # trained from scratch live, and the 1/8 branch is a single linear map that needs no regularising.
        self.dropout = nn.Dropout2d(dropout)
        self.high_classifier = nn.Conv2d(inter_channels, 1, 1)
        self.low_classifier = nn.Conv2d(low_channels, 1, 1)
        self.fine_classifier = None if fine_channels is None else nn.Conv2d(fine_channels, 1, 1)
        self.upsample: nn.Module = Bilinear()  # no weights; an export swaps in its matrix form (same function)

    def forward(self, low: torch.Tensor, high: torch.Tensor, size: tuple[int, int],
                fine: torch.Tensor | None = None) -> torch.Tensor:
        # Whole pixels: an exported graph (ONNX tracing) then holds the pooling of its fixed input size.
        kernel, stride = pool_geometry(int(high.shape[-2]), int(high.shape[-1]))
        gate = torch.sigmoid(self.scale(F.avg_pool2d(high, kernel, stride)))
        # At 224 x 224 the pooled gate is 1 x 1, and bilinear upsampling of a single value is that value
        # everywhere: broadcasting it is the same and spares the exported graph a Resize.
        if gate.shape[-2:] != (1, 1):
            gate = self.upsample(gate, high.shape[-2:])
        # The paper upsamples the gated features x2, then applies the 1-class 1x1 conv. Both are linear and the
        # interpolation weights sum to 1, so classifying first and upsampling the 1-channel map computes the same
        # function (to float rounding) with a 128x smaller upsampling.
        x = self.high_classifier(self.dropout(self.cbr(high) * gate))
        x = self.upsample(x, low.shape[-2:]) + self.low_classifier(low)
        if self.fine_classifier is not None:
            assert fine is not None  # a model with the fine head passes its tap
            x = self.upsample(x, fine.shape[-2:]) + self.fine_classifier(fine)
        return self.upsample(x, size)


class PaperSegmenter(nn.Module):
    """Input N x 3 x H x W in [0, 1] (normalised inside for the ImageNet backbone); output N x 1 x H x W logits
    (apply a sigmoid for the paper's output)."""

    def __init__(self, dropout: float = paper.DROPOUT, fine: bool = False) -> None:
        super().__init__()
        self.taps = (FINE_TAP, LOW_TAP, HIGH_TAP) if fine else (LOW_TAP, HIGH_TAP)
        self.normalize = ImageNetNormalize()
        self.backbone = PaperBackbone((_FINE_BLOCK, _LOW_BLOCK) if fine else (_LOW_BLOCK,))
        *fine_channels, low_channels = self.backbone.tap_channels
        self.head = PaperHead(low_channels, self.backbone.high_channels, dropout=dropout,
                              fine_channels=fine_channels[0] if fine else None)

    def backbone_state_prefix(self) -> str:
        return "backbone.features."

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        *fine, low, high = self.backbone(self.normalize(x))
        return self.head(low, high, x.shape[-2:], fine[0] if fine else None)
