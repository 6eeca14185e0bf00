"""The paper's segmentation metrics on thresholded masks: the one place IoU and pixel accuracy are computed.

IoU and pixel accuracy are computed per image and averaged over images, as the paper reports them; precision at
IoU > t is the share of images whose IoU exceeds t. Training, evaluation, annotation quality and the demo all
score masks through `per_image_scores`.

Images without canopy in the truth. IoU is undefined for them when nothing is predicted (0 / 0), and any
prediction scores 0 however small it is, so their IoU is NaN here: they are left out of the mean IoU and of the
precision figures (every frame of the paper shows vines, so its figures mean the same), counted apart, and
scored by their false-positive rate (the share of their pixels predicted as canopy). Pixel accuracy covers
every image.

Pixels left out (a site's ignore/ masks, a label-index mask's 255: a watermark, an unsure border) count in no
figure: a target marks them IGNORED, and they are neither predicted canopy, nor truth, nor in the accuracy.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from vinetrain.core import paper
from vinetrain.core.errors import VinetrainError
from vinetrain.core.io import read_mask

# The target value of a pixel left out of every figure and of the loss (an ignore mask's, or a label-index
# mask's 255): below 0, so that `target > 0.5` never takes it for canopy.
IGNORED = -1.0


def as_target(mask: np.ndarray, ignore: np.ndarray | None = None) -> np.ndarray:
    """The float32 target of a boolean mask: 1 canopy, 0 background, IGNORED where `ignore` is set."""
    target = np.asarray(mask, dtype=np.float32)
    return target if ignore is None else np.where(ignore, np.float32(IGNORED), target)


def per_image_scores(probabilities: np.ndarray, target: np.ndarray,
                     threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """(IoU, pixel accuracy) of each image: probabilities and target N x 1 x H x W, target in {0, 1}, or IGNORED
    for a pixel left out of both figures.

    IoU is NaN for an image whose truth has no canopy (see the module doc); pixel accuracy is NaN for one whose
    every pixel is left out.
    """
    probabilities, target = np.asarray(probabilities), np.asarray(target)
    counted = (target >= 0).reshape(len(target), -1)
    predicted = (probabilities > threshold).reshape(len(probabilities), -1) & counted
    truth = (target > 0.5).reshape(len(target), -1)
    intersection = (predicted & truth).sum(1)
    union = (predicted | truth).sum(1)
    with np.errstate(invalid="ignore", divide="ignore"):
        iou = np.where(truth.any(1), intersection / np.maximum(union, 1), np.nan)
        accuracy = ((predicted == truth) & counted).sum(1) / counted.sum(1)
    return iou, accuracy


def mask_scores(predicted: np.ndarray, truth: np.ndarray, ignore: np.ndarray | None = None) -> tuple[float, float]:
    """(IoU, pixel accuracy) of one boolean mask against the truth (IoU NaN when the truth is empty), leaving out
    the pixels of `ignore`."""
    if predicted.shape != truth.shape or (ignore is not None and ignore.shape != truth.shape):
        raise VinetrainError(f"masks of different sizes: {predicted.shape} and {truth.shape}")
    iou, accuracy = per_image_scores(np.asarray(predicted, np.float32)[None], as_target(truth, ignore)[None], 0.5)
    return float(iou[0]), float(accuracy[0])


def summarize(iou: Sequence[float] | np.ndarray, accuracy: Sequence[float] | np.ndarray,
              levels: Sequence[float] = paper.PRECISION_IOU_LEVELS) -> dict:
    """Mean IoU, mean pixel accuracy and precision at IoU > each level, over the given images.

    `iou` is NaN for images without canopy in the truth: they count in `empty_truth` instead (None values in
    the other figures when no image has canopy).
    """
    iou_a = np.asarray(iou, dtype=np.float64)
    accuracy_a = np.asarray(accuracy, dtype=np.float64)
    if iou_a.size == 0:
        raise VinetrainError("no images to summarize")
    if np.isnan(accuracy_a).any():
        raise VinetrainError(f"{int(np.isnan(accuracy_a).sum())} image(s) have every pixel left out (ignore masks "
                             "that cover the whole frame); nothing of them can be scored")
    canopy = ~np.isnan(iou_a)
    scored = iou_a[canopy]
    return {
        "iou": float(scored.mean()) if scored.size else None,
        "pixel_accuracy": float(accuracy_a.mean()),
        "precision_at_iou": {f"{level:g}": float((scored > level).mean()) if scored.size else None
                             for level in levels},
        "n_images": int(iou_a.size),
        "empty_truth": {
            "n_images": int((~canopy).sum()),
            "false_positive_rate": float(1.0 - accuracy_a[~canopy].mean()) if (~canopy).any() else None,
        },
    }


def mean_mask_iou(masks: Path, truth: Path, names: Sequence[str]) -> float:
    """Mean IoU of the masks `names` in folder `masks` against the same names in `truth`.

    Measures annotations against ground truth where one exists, as on the synthetic vineyard; images whose
    truth is empty are left out, as everywhere.
    """
    if not names:
        raise VinetrainError(f"{masks}: no masks to compare with {truth}")
    scores = [mask_scores(read_mask(masks / name), read_mask(truth / name))[0] for name in names]
    if np.isnan(scores).all():
        raise VinetrainError(f"{truth}: no true mask has canopy; IoU is undefined")
    return float(np.nanmean(scores))
