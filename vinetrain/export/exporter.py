"""`vinetrain export`: a checkpoint -> one ONNX file (FP32, FP16 or INT8), checked against PyTorch.

    export(CKPT, MODEL.onnx) -> the graph (graph.py), optimised unless told not to, at the precision asked
    (precision.py), with its metadata (metadata.py), written only when it passes the parity check (parity.py);
    a file over the limits is kept as MODEL.rejected.onnx for inspection and the export fails.
"""

from __future__ import annotations

import importlib.util
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import onnx

from vinetrain import __version__
from vinetrain.core import paper
from vinetrain.core.errors import VinetrainError
from vinetrain.core.io import atomic_write_bytes, check_data_folder, check_outputs, require_suffix
from vinetrain.core.run import RunOptions
from vinetrain.export import graph, parity, precision
from vinetrain.export.inference import inference_form
from vinetrain.export.metadata import set_metadata, sha256_of
from vinetrain.export.parity import Parity
from vinetrain.export.settings import ExportSettings
from vinetrain.model.checkpoint import load_network, validation_metrics
from vinetrain.model.info import count_macs
from vinetrain.runtime.metadata import checkpoint_threshold


@dataclass(frozen=True)
class ExportResult:
    path: Path
    metadata: dict[str, Any]
    parity: Parity  # ONNX Runtime's
    size_mb: float
    other_parity: tuple[Parity, ...] = ()  # in the runtime the file is made for, when not ONNX Runtime


def rejected_path(out: Path) -> Path:
    return out.with_name(f"{out.stem}.rejected.onnx")


def export(checkpoint: str | Path, out: str | Path, data: str | Path | None = None,
           settings: ExportSettings = ExportSettings(), run: RunOptions | None = None) -> ExportResult:
    """Export checkpoint `checkpoint` to the ONNX file `out`; `data` (a DS) gives parity and calibration frames."""
    checkpoint, out = Path(checkpoint), Path(out)
    _check_paths(checkpoint, out, data, settings, (run or RunOptions()).overwrite)
    state, model, input_size = load_network(checkpoint)
    threshold = checkpoint_threshold(state)
    # Training and validation frames only: the test site stays unseen by calibration, so that an INT8 file's
    # test IoU means what it says.
    frames = parity.sample_frames(data, input_size, settings.frames, splits=("train", "val"))

    exported = graph.to_onnx(inference_form(model), input_size, settings.opset, settings.dynamic_batch)
    if settings.optimize:
        exported = graph.optimize(exported)
    if settings.simplify:
        exported = graph.simplify(exported)
    fp16_mode = precision.resolve_fp16_mode(settings.fp16_mode, settings.target) if settings.fp16 else None
    if fp16_mode == "weights":
        exported = precision.fp16_weights(exported)
    elif fp16_mode == "full":
        exported = precision.fp16_full(exported)
    elif settings.int8 and settings.quantizer == "nncf":
        exported = precision.quantize_int8_nncf(exported, frames)
    elif settings.int8:
        exported = precision.quantize_int8(exported, frames)

    metadata = {
        "vinetrain": __version__,
        "model": state["arch"],
        "input_size": list(input_size),
        "input": "RGB float32 N x 3 x H x W in [0, 1]",
        "normalization": {"mean": list(paper.IMAGENET_MEAN), "std": list(paper.IMAGENET_STD),
                          "where": "inside the graph"},
        "output": "canopy probability N x 1 x H x W (sigmoid)",
        "threshold": threshold,
        "precision": settings.precision,
        "fp16_mode": fp16_mode,
        "quantizer": settings.quantizer if settings.int8 else None,
        "macs": count_macs(model, *input_size),  # per frame, for the achieved GFLOP/s of `vinetrain bench`
        "opset": settings.opset,
        "dynamic_batch": settings.dynamic_batch,
        "optimized": settings.optimize,
        "simplified": settings.simplify,
        "pruned": bool(state.get("channels")),
        "source": {"path": str(checkpoint), "sha256": sha256_of(checkpoint),
                   "val_metrics": validation_metrics(state)},
    }
    candidate = set_metadata(exported, metadata).SerializeToString()
    checks = _parity_checks(candidate, parity.torch_probabilities(model, frames), frames, settings, threshold,
                            str(data) if data is not None else "random")
    for runtime, check in checks.items():
        metadata["parity" if runtime == "onnxruntime" else f"parity_{runtime}"] = check.as_dict()
    final = set_metadata(onnx.load_from_string(candidate), metadata).SerializeToString()
    if failed := [check for check in checks.values() if not check.passed]:
        kept = atomic_write_bytes(rejected_path(out), final)
        raise VinetrainError(f"{out}: {failed[0].summary()}; the file is kept as {kept} for inspection")
    atomic_write_bytes(out, final)
    return ExportResult(path=out, metadata=metadata, parity=checks["onnxruntime"], size_mb=len(final) / 1e6,
                        other_parity=tuple(check for runtime, check in checks.items() if runtime != "onnxruntime"))


def _parity_checks(candidate: bytes, reference: np.ndarray, frames: np.ndarray, settings: ExportSettings,
                   threshold: float, frames_from: str) -> dict[str, Parity]:
    """Parity in ONNX Runtime and, for NNCF's INT8 (made to run in OpenVINO) where OpenVINO is installed, in
    OpenVINO too: both run their own int8 kernels, which differ between CPU classes (vinetrain.core.cpu)."""
    checks = {"onnxruntime": parity.check_parity(reference, parity.onnx_probabilities(candidate, frames),
                                                 settings.precision, threshold, frames_from)}
    if settings.int8 and settings.quantizer == "nncf" and importlib.util.find_spec("openvino") is not None:
        from vinetrain.runtime.predictor import load_model

        with tempfile.TemporaryDirectory(prefix="vinetrain-parity-") as folder:
            path = Path(folder) / "candidate.onnx"
            path.write_bytes(candidate)
            probabilities = load_model(path, "cpu", "openvino").predict(frames)
        checks["openvino"] = parity.check_parity(reference, probabilities, settings.precision, threshold,
                                                 frames_from, runtime="openvino")
    return checks


def _check_paths(checkpoint: Path, out: Path, data: str | Path | None, settings: ExportSettings,
                 overwrite: bool) -> None:
    require_suffix("-o", out, ".onnx")
    check_outputs({"-o": out, "the copy kept if parity fails": rejected_path(out)}, [checkpoint, data], overwrite)
    if settings.int8 and data is None:
        raise VinetrainError("--int8 needs --data: INT8 quantization is calibrated on real frames (a data set "
                             "from `vinetrain build-dataset` at the model's size)")
    if settings.int8 and settings.quantizer == "nncf" and importlib.util.find_spec("nncf") is None:
        raise VinetrainError("--quantizer nncf needs NNCF, which is not installed: pip install 'vinetrain[openvino]'")
    check_data_folder(data)
