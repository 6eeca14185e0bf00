"""Losses on logits: the paper's soft IoU, and BCE + soft IoU."""

from __future__ import annotations

import torch
import torch.nn.functional as F

# Added to intersection and union: an all-background mask then still pulls predictions down (1 - 1/(|P|+1))
# instead of giving a constant loss of 1, and an empty pair scores 0 loss rather than 0/0.
SMOOTH = 1.0


def soft_iou_loss(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Mean over samples of 1 - |P*Y| / (|P| + |Y| - |P*Y|), P = sigmoid(logits), in float32; pixels whose
    target is negative (core.metrics.IGNORED) count in neither P nor Y."""
    counted = (target >= 0).flatten(1)
    p = torch.sigmoid(logits.float()).flatten(1) * counted
    y = target.float().clamp(min=0).flatten(1)
    intersection = (p * y).sum(1)
    union = p.sum(1) + y.sum(1) - intersection
    return (1.0 - (intersection + SMOOTH) / (union + SMOOTH)).mean()


def bce_iou_loss(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    counted = (target >= 0).float()
    bce = F.binary_cross_entropy_with_logits(logits.float(), target.float().clamp(min=0), weight=counted,
                                             reduction="sum") / counted.sum().clamp(min=1)
    return bce + soft_iou_loss(logits, target)


LOSSES = {"iou": soft_iou_loss, "bce_iou": bce_iou_loss}
