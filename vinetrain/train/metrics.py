"""The paper's segmentation metrics on thresholded masks.

IoU and pixel accuracy are computed per image and averaged over images, as the paper reports them; precision at
IoU > t is the share of images whose IoU exceeds t. An image where both masks are empty has IoU 1.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from vinetrain import paper


def per_image_scores(probabilities: torch.Tensor, target: torch.Tensor,
                     threshold: float) -> tuple[torch.Tensor, torch.Tensor]:
    """(IoU, pixel accuracy) of each image: probabilities and target N x 1 x H x W, target in {0, 1}."""
    predicted = (probabilities > threshold).flatten(1)
    truth = (target > 0.5).flatten(1)
    intersection = (predicted & truth).sum(1).float()
    union = (predicted | truth).sum(1).float()
    iou = torch.where(union > 0, intersection / union.clamp(min=1), torch.ones_like(union))
    accuracy = (predicted == truth).float().mean(1)
    return iou, accuracy


def summarize(iou: Sequence[float], accuracy: Sequence[float],
              levels: Sequence[float] = paper.PRECISION_IOU_LEVELS) -> dict:
    """Mean IoU, mean pixel accuracy and precision at IoU > each level, over the given images."""
    iou_a = np.asarray(iou, dtype=np.float64)
    accuracy_a = np.asarray(accuracy, dtype=np.float64)
    if iou_a.size == 0:
        raise ValueError("no images to summarize")
    return {
        "iou": float(iou_a.mean()),
        "pixel_accuracy": float(accuracy_a.mean()),
        "precision_at_iou": {f"{level:g}": float((iou_a > level).mean()) for level in levels},
        "n_images": int(iou_a.size),
    }
