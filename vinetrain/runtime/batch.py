"""The batch every backend's predict takes and how one runs it: shared by the ONNX Runtime, OpenVINO and PyTorch
predictors (and the benchmark's bare sessions), below vinetrain.runtime.predictor, which picks among them."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from vinetrain.core.errors import VinetrainError


def as_batch(images: Any) -> np.ndarray:
    """N x 3 x H x W float32 from a numpy array (or anything numpy reads: a CPU tensor)."""
    array = np.asarray(images)
    if array.ndim != 4 or array.shape[1] != 3:
        raise VinetrainError(f"predict: expected images N x 3 x H x W, got shape {array.shape}")
    return np.ascontiguousarray(array, dtype=np.float32)


def frame_by_frame(run: Callable[[np.ndarray], np.ndarray], batch: np.ndarray, single_batch: bool) -> np.ndarray:
    """`run` on the whole batch, or on one frame at a time for a model exported at batch 1 (no --dynamic-batch)."""
    if single_batch and len(batch) != 1:
        return np.concatenate([run(frame[None]) for frame in batch])
    return run(batch)
