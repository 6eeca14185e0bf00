"""Checkpoints as Predictors, in PyTorch: the training side's backend (`vinetrain[train]`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from vinetrain.core import paper
from vinetrain.core.device import resolve_device
from vinetrain.model.checkpoint import load_checkpoint, restore_model
from vinetrain.model.registry import WithSigmoid
from vinetrain.runtime.batch import as_batch
from vinetrain.runtime.metadata import checkpoint_threshold


class TorchPredictor:
    def __init__(self, model: torch.nn.Module, name: str, input_size: tuple[int, int], device: torch.device,
                 threshold: float = paper.SEG_THRESHOLD) -> None:
        # NHWC runs this network's depthwise convs about twice as fast on CPU as well as on CUDA.
        self.model = WithSigmoid(model).to(device).to(memory_format=torch.channels_last).eval()
        self.name = name
        self.input_size = input_size
        self.device = device
        self.threshold = threshold

    @torch.inference_mode()
    def predict(self, images: np.ndarray) -> np.ndarray:
        batch = torch.from_numpy(as_batch(images)).to(self.device).contiguous(memory_format=torch.channels_last)
        return self.model(batch).float().cpu().numpy()


def load_checkpoint_predictor(path: Path, device: str, threads: int | None = None) -> TorchPredictor:
    if threads is not None:
        torch.set_num_threads(threads)  # PyTorch has no per-model thread count
    checkpoint = load_checkpoint(path)
    model = restore_model(checkpoint, path)
    return TorchPredictor(model, checkpoint["arch"], tuple(checkpoint["input_size"]), resolve_device(device),
                          checkpoint_threshold(checkpoint))
