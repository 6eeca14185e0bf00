"""Does the exported file compute what PyTorch computed? Checked on every export, on real frames when given.

Max absolute difference of the probabilities, and the IoU between the masks thresholded at the model's
threshold, pooled over all frames (intersection and union summed, so frames without canopy count too; two
empty masks agree, IoU 1). The limits per precision are those a user can rely on: an FP32 file computes the
same masks, a lower precision may flip a few border pixels. Without a data set only the probabilities are
compared (see RANDOM_FRAME_LIMITS).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from vinetrain.core.cpu import cpu_flags, int8_class
from vinetrain.core.errors import VinetrainError
from vinetrain.core.io import read_rgb
from vinetrain.dataset.layout import SPLITS, read_manifest
from vinetrain.model.registry import WithSigmoid
from vinetrain.runtime.preprocess import to_chw
from vinetrain.runtime.sessions import ort_session

# precision -> (max abs difference of probabilities or None, minimum mask IoU)
LIMITS: dict[str, tuple[float | None, float]] = {"fp32": (1e-4, 0.999), "fp16": (None, 0.99), "int8": (None, 0.97)}
# Without a data set the frames are noise, on which a network is unsure: its probabilities crowd around the
# threshold, where the smallest difference flips pixels, so the masks say nothing and only the probabilities
# are compared. Noise also drives the activations far outside the range the network was trained on, where
# float16 weights move a probability by a few hundredths (measured: up to 0.034 on a briefly trained network),
# hence the looser FP16 limit; an FP32 file must still agree to 1e-4. (INT8 always has real frames.)
RANDOM_FRAME_LIMITS = {"fp32": 1e-4, "fp16": 0.05}


@dataclass(frozen=True)
class Parity:
    precision: str
    frames: int
    frames_from: str  # the data set, or "random"
    max_abs_diff: float
    mask_iou: float
    threshold: float
    max_abs_diff_limit: float | None
    mask_iou_limit: float
    passed: bool
    runtime: str = "onnxruntime"
    cpu: str = ""  # the int8 class of the CPU it ran on (vinetrain.core.cpu): INT8 kernels differ between classes

    def as_dict(self) -> dict:
        return asdict(self)

    def summary(self) -> str:
        limit = (f" (limit {self.max_abs_diff_limit:g})" if self.max_abs_diff_limit is not None
                 else f" (no limit at {self.precision}: the mask IoU decides)")
        verdict = "passed" if self.passed else "FAILED"
        where = f" in {self.runtime}" + (f" on {self.cpu}" if self.cpu else "")
        return (f"parity {verdict}{where}, {self.frames} {self.frames_from} frames: max |p_onnx - p_torch| = "
                f"{self.max_abs_diff:.2e}{limit}, mask IoU {self.mask_iou:.5f} (limit {self.mask_iou_limit})")


def sample_frames(data: str | Path | None, input_size: tuple[int, int], count: int, seed: int = 0,
                  splits: tuple[str, ...] = SPLITS) -> np.ndarray:
    """N x 3 x H x W float32 frames in [0, 1]: images of DS `data` in `splits` (in manifest order, spread
    evenly), or uniform noise when there is no data set."""
    height, width = input_size
    if data is None:
        return np.random.default_rng(seed).random((count, 3, height, width), dtype=np.float32)
    samples = [sample for sample in read_manifest(data) if sample.split in splits]
    if not samples:
        raise VinetrainError(f"{data}: the data set has no images in its {' or '.join(splits)} split")
    picks = np.unique(np.linspace(0, len(samples) - 1, min(count, len(samples))).round().astype(int))
    frames = []
    for index in picks:
        image = read_rgb(Path(data) / samples[index].image)
        if image.shape[:2] != (height, width):
            raise VinetrainError(f"{data}: images are {image.shape[1]}x{image.shape[0]} but the model takes "
                                 f"{width}x{height}; pass a data set built at the model's size")
        frames.append(to_chw(image))
    return np.stack(frames)


def torch_probabilities(model: nn.Module, frames: np.ndarray) -> np.ndarray:
    with torch.inference_mode():
        return WithSigmoid(model).eval()(torch.from_numpy(frames)).numpy()


def onnx_probabilities(model: str | Path | bytes, frames: np.ndarray) -> np.ndarray:
    """ONNX Runtime's output on the CPU for a file or a serialized model."""
    session = ort_session(model)
    name = session.get_inputs()[0].name
    # One frame at a time: a file exported without --dynamic-batch takes batch 1 only.
    return np.concatenate([session.run(None, {name: frame[None]})[0] for frame in frames]).astype(np.float32)


def pooled_mask_iou(a: np.ndarray, b: np.ndarray, threshold: float) -> float:
    mask_a, mask_b = a > threshold, b > threshold
    union = np.logical_or(mask_a, mask_b).sum()
    return float(np.logical_and(mask_a, mask_b).sum() / union) if union else 1.0


def check_parity(reference: np.ndarray, exported: np.ndarray, precision: str, threshold: float,
                 frames_from: str, runtime: str = "onnxruntime") -> Parity:
    diff_limit, iou_limit = LIMITS[precision]
    if frames_from == "random":
        diff_limit, iou_limit = RANDOM_FRAME_LIMITS[precision], 0.0
    max_abs_diff = float(np.abs(reference - exported).max())
    iou = pooled_mask_iou(reference, exported, threshold)
    passed = iou >= iou_limit and (diff_limit is None or max_abs_diff <= diff_limit)
    return Parity(precision, len(reference), frames_from, max_abs_diff, iou, threshold, diff_limit, iou_limit,
                  passed, runtime, int8_class(cpu_flags()))
