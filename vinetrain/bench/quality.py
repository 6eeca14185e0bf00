"""What each benchmark row computes, beside how fast: its test IoU on `--data`, and with `--torch CKPT` its parity
against PyTorch on `--data` frames, with the limits `vinetrain export` applies (vinetrain.export.parity).

A row runs the same session it was timed in, so a runtime's own compute (OpenVINO's bf16, an INT8 file's kernels)
is what is checked. A bf16 row is held to the FP16 limits, the nearest precision `export` writes. A file exported
from another checkpoint than `--torch` (its recorded sha256 differs) has no parity: it would compare two networks.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from vinetrain.core.errors import VinetrainError
from vinetrain.core.metrics import summarize
from vinetrain.dataset.split import SplitImages
from vinetrain.evaluate import score_images

PARITY_FRAMES = 32  # as many as `export` checks by default
LIMITS_OF = {"fp32": "fp32", "fp16": "fp16", "bf16": "fp16", "int8": "int8"}


@dataclass(frozen=True)
class Quality:
    test_iou: float | None = None
    parity_max_abs_diff: float | None = None
    parity_mask_iou: float | None = None
    parity_passed: bool | None = None
    parity_note: str = ""  # why there is no parity, when --torch was given


class Checks:
    """The test split of `data` and, with `checkpoint`, PyTorch's probabilities on `data` frames."""

    def __init__(self, data: Path, checkpoint: Path | None) -> None:
        self.test = SplitImages(data, "test")
        if len(self.test) == 0:
            raise VinetrainError(f"--data {data}: the test split is empty; bench scores each row on it")
        self.image_size = self.test.load(0)[0].shape[:2]
        self.reference: np.ndarray | None = None
        if checkpoint is not None:
            from vinetrain.export import parity
            from vinetrain.export.metadata import sha256_of
            from vinetrain.model.checkpoint import load_network

            _, model, input_size = load_network(checkpoint)
            # Test frames: an INT8 file was calibrated on the other splits, so parity here is on frames it never saw.
            self.frames = parity.sample_frames(data, input_size, PARITY_FRAMES, splits=("test",))
            self.reference = parity.torch_probabilities(model, self.frames)
            self.sha256 = sha256_of(checkpoint)
            self.check_parity = parity.check_parity
            self.frames_from = str(data)

    def row(self, predict: Callable[[np.ndarray], np.ndarray], input_size: tuple[int, int], precision: str,
            threshold: float, source_sha256: str | None) -> Quality:
        """The quality of a row that predicts with `predict`; `source_sha256`: the checkpoint its file was
        exported from (None: the PyTorch row itself, the reference)."""
        if tuple(self.image_size) != tuple(input_size):
            return Quality(parity_note=f"--data images are {self.image_size[1]}x{self.image_size[0]}, the model "
                           f"takes {input_size[1]}x{input_size[0]}: no test IoU or parity")
        ious, accuracies = score_images(SimpleNamespace(predict=predict), self.test, threshold)
        test_iou = summarize(ious, accuracies)["iou"]
        if self.reference is None or source_sha256 is None:
            return Quality(test_iou=test_iou)
        if source_sha256 != self.sha256:
            return Quality(test_iou=test_iou, parity_note="exported from another checkpoint than --torch")
        check = self.check_parity(self.reference, predict(self.frames), LIMITS_OF[precision], threshold,
                                  self.frames_from)
        return Quality(test_iou, check.max_abs_diff, check.mask_iou, check.passed)
