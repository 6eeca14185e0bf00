import math

import numpy as np
import pytest
import torch

from vinetrain.core.metrics import per_image_scores, summarize
from vinetrain.train.loss import bce_iou_loss, soft_iou_loss


def logit(p: float) -> float:
    return math.log(p / (1 - p))


# Two 2x2 samples. Sample 1: P = .8 .6 .2 .1, Y = 1 1 0 0 -> |PY| = 1.4, |P| + |Y| - |PY| = 1.7 + 2 - 1.4 = 2.3.
# Sample 2: P = .5 .5 ~0 ~0, Y = 0 -> |PY| = 0, union = 1.0. With the smoothing of 1 (loss.SMOOTH):
# 1 - 2.4/3.3 = 0.2727..., 1 - 1/2 = 0.5; mean 0.386363...
PROBS = [[0.8, 0.6, 0.2, 0.1], [0.5, 0.5, 1e-9, 1e-9]]
TARGET = [[1, 1, 0, 0], [0, 0, 0, 0]]


def _tensors():
    logits = torch.tensor([[logit(p) for p in row] for row in PROBS], dtype=torch.float64).view(2, 1, 2, 2)
    return logits, torch.tensor(TARGET, dtype=torch.float32).view(2, 1, 2, 2)


def test_soft_iou_loss_matches_hand_computation():
    logits, target = _tensors()
    assert soft_iou_loss(logits, target).item() == pytest.approx((1 - 2.4 / 3.3 + 0.5) / 2, abs=1e-6)


def test_bce_iou_adds_binary_cross_entropy():
    logits, target = _tensors()
    # -mean(y log p + (1 - y) log(1 - p)) over the 8 pixels
    bce = -(math.log(0.8) + math.log(0.6) + math.log(0.8) + math.log(0.9) + 2 * math.log(0.5)) / 8
    expected = bce + (1 - 2.4 / 3.3 + 0.5) / 2
    assert bce_iou_loss(logits, target).item() == pytest.approx(expected, abs=1e-6)


def test_soft_iou_loss_of_a_perfect_prediction_is_zero_and_has_gradients():
    target = torch.zeros(1, 1, 4, 4)
    target[..., :2, :] = 1
    logits = (target * 40 - 20).requires_grad_()
    assert soft_iou_loss(logits, target).item() == pytest.approx(0, abs=1e-6)
    background = torch.zeros(1, 1, 4, 4, requires_grad=True)
    soft_iou_loss(background, torch.zeros(1, 1, 4, 4)).backward()
    assert (background.grad > 0).all()  # an empty mask still pushes predictions down


def masks(*rows: str) -> torch.Tensor:
    return torch.tensor([[float(c) for c in row] for row in rows]).view(1, 1, len(rows), len(rows[0]))


def test_per_image_scores_on_hand_made_masks():
    truth = torch.cat([
        masks("1100", "1100", "0000", "0000"),  # 4 canopy pixels
        masks("0000", "0000", "0000", "0000"),  # nothing to find
        masks("1111", "1111", "0000", "0000"),
    ])
    probabilities = torch.cat([
        masks("1110", "1000", "1100", "0000") * 0.95,  # 3 found, 1 missed, 3 false -> IoU 3/7, accuracy 12/16
        masks("0000", "0000", "0000", "0000"),  # no canopy to find -> IoU undefined (NaN), accuracy 1
        masks("1111", "1111", "0000", "0000") * 0.9,  # exactly at the threshold is not canopy -> IoU 0
    ])
    iou, accuracy = per_image_scores(probabilities.numpy(), truth.numpy(), threshold=0.9)
    assert iou[[0, 2]].tolist() == pytest.approx([3 / 7, 0.0])
    assert np.isnan(iou[1])
    assert accuracy.tolist() == pytest.approx([12 / 16, 1.0, 8 / 16])


def test_summarize_means_over_images_and_precision_shares():
    summary = summarize([3 / 7, 1.0, 0.0, 0.65], [0.75, 1.0, 0.5, 0.9])
    assert summary["iou"] == pytest.approx((3 / 7 + 1 + 0 + 0.65) / 4)
    assert summary["pixel_accuracy"] == pytest.approx(3.15 / 4)
    # IoU > 0.4: 0.43, 1, 0.65; > 0.5 and > 0.6: 1, 0.65; > 0.7: 1
    assert summary["precision_at_iou"] == {"0.4": 0.75, "0.5": 0.5, "0.6": 0.5, "0.7": 0.25}
    assert summary["n_images"] == 4
    assert summary["empty_truth"] == {"n_images": 0, "false_positive_rate": None}


def test_images_without_canopy_are_counted_apart_with_their_false_positive_rate():
    # Two images with canopy (IoU 0.5 and 0.9) and two without: one clean, one with 10% of its pixels predicted.
    summary = summarize([0.5, float("nan"), 0.9, float("nan")], [0.8, 1.0, 0.95, 0.9])
    assert summary["iou"] == pytest.approx(0.7)
    assert summary["precision_at_iou"] == {"0.4": 1.0, "0.5": 0.5, "0.6": 0.5, "0.7": 0.5}
    assert summary["pixel_accuracy"] == pytest.approx((0.8 + 1.0 + 0.95 + 0.9) / 4)
    assert summary["n_images"] == 4
    assert summary["empty_truth"]["n_images"] == 2
    assert summary["empty_truth"]["false_positive_rate"] == pytest.approx(0.05)
    nothing = summarize([float("nan")], [0.7])
    assert nothing["iou"] is None and nothing["precision_at_iou"]["0.5"] is None
