"""One inference interface over the ways of running the segmenter.

    predictor = load_model("runs/x/best.pt", device="auto")   # or a .onnx file
    probabilities = predictor.predict(images)   # float N x 3 x H x W in [0, 1] -> float N x 1 x H x W in [0, 1]

Evaluation, control, simulation and benchmarks use only this, so a new backend joins in one place.
"""

from __future__ import annotations

from pathlib import Path
from typing import Protocol

import numpy as np
import torch

from vinetrain.core import paper
from vinetrain.core.device import resolve_device
from vinetrain.core.errors import VinetrainError
from vinetrain.model import WithSigmoid
from vinetrain.model.checkpoint import describe_file, is_onnx_file, load_checkpoint, restore_model
from vinetrain.runtime.metadata import checkpoint_threshold, onnx_threshold, session_metadata
from vinetrain.runtime.model_checks import check_model
from vinetrain.runtime.sessions import ort_session


class Predictor(Protocol):
    name: str  # architecture or backend description
    input_size: tuple[int, int]  # (height, width) the model was trained at
    threshold: float  # on the probabilities, from training (or the file's metadata)

    def predict(self, images: np.ndarray | torch.Tensor) -> np.ndarray: ...


def _as_batch(images: np.ndarray | torch.Tensor) -> np.ndarray:
    array = images.detach().cpu().numpy() if isinstance(images, torch.Tensor) else np.asarray(images)
    if array.ndim != 4 or array.shape[1] != 3:
        raise VinetrainError(f"predict: expected images N x 3 x H x W, got shape {array.shape}")
    return np.ascontiguousarray(array, dtype=np.float32)


class TorchPredictor:
    def __init__(self, model: torch.nn.Module, name: str, input_size: tuple[int, int], device: torch.device,
                 threshold: float = paper.SEG_THRESHOLD) -> None:
        # NHWC runs this network's depthwise convs about twice as fast on CPU as well as on CUDA.
        self.model = WithSigmoid(model).to(device, memory_format=torch.channels_last).eval()
        self.name = name
        self.input_size = input_size
        self.device = device
        self.threshold = threshold

    @torch.inference_mode()
    def predict(self, images: np.ndarray | torch.Tensor) -> np.ndarray:
        batch = torch.from_numpy(_as_batch(images)).to(self.device).contiguous(memory_format=torch.channels_last)
        return self.model(batch).float().cpu().numpy()


class OnnxPredictor:
    """An ONNX file in ONNX Runtime, checked against what the pipeline feeds and reads before it runs
    (vinetrain.runtime.model_checks). Files of `vinetrain export` carry their input size and threshold in their
    metadata; other files are taken at the size their input declares and the paper's threshold."""

    def __init__(self, path: Path, device: torch.device, threads: int | None = None) -> None:
        if not is_onnx_file(path):  # before ONNX Runtime, whose protobuf error does not say what the file is
            raise VinetrainError(f"{path}: not an ONNX model: {describe_file(path)}")
        providers = ("CUDAExecutionProvider",) if device.type == "cuda" else ()
        self.session = ort_session(path, providers=(*providers, "CPUExecutionProvider"), threads=threads)
        self.metadata = session_metadata(self.session, str(path))
        fit = check_model(self.session.get_inputs(), self.session.get_outputs(), self.metadata, str(path))
        self.input_name = fit.input_name
        self.single_batch = fit.single_batch
        self.input_size = fit.input_size
        self.threshold = onnx_threshold(self.metadata)
        self.precision = self.metadata.get("precision", "fp32")
        self.name = f"onnx:{path.name}"

    def predict(self, images: np.ndarray | torch.Tensor) -> np.ndarray:
        # The exported graph ends in the sigmoid (vinetrain.model.WithSigmoid), so outputs are probabilities.
        batch = _as_batch(images)
        if self.single_batch and len(batch) != 1:  # exported at batch 1 (no --dynamic-batch)
            return np.concatenate([self.session.run(None, {self.input_name: frame[None]})[0] for frame in batch])
        return self.session.run(None, {self.input_name: batch})[0]


def load_model(path: str | Path, device: str = "auto") -> Predictor:
    """A Predictor for a vinetrain checkpoint (.pt) or an ONNX file (.onnx), refused with VinetrainError
    before any frame when it is not what its suffix says or does not fit the pipeline."""
    path = Path(path)
    torch_device = resolve_device(device)
    if path.suffix.lower() == ".onnx":
        if not path.is_file():
            raise VinetrainError(f"{path}: ONNX file not found")
        return OnnxPredictor(path, torch_device)
    checkpoint = load_checkpoint(path)
    model = restore_model(checkpoint, path)
    return TorchPredictor(model, checkpoint["arch"], tuple(checkpoint["input_size"]), torch_device,
                          checkpoint_threshold(checkpoint))
