"""Checkpoints: plain dicts of tensors and Python values, so `torch.load(..., weights_only=True)` reads them.

    format, arch, model (state dict), config (TrainConfig as a dict), data (data-set path), input_size [H, W],
    epoch (epochs completed), metrics (one row per epoch), early_stopping, stopped (why training ended, or ""),
    optimizer, scheduler, scaler (their state dicts; scheduler and scaler may be None)
    channels (optional): the layer widths of a pruned network, from `channel_spec`; absent for a full one
    val_metrics (optional): validation IoU / pixel accuracy of these weights, e.g. measured after pruning

Every later stage (evaluate, prune, export, bench, control) reads checkpoints through `load_checkpoint` and
`restore_model`, so a pruned checkpoint is taken everywhere a trained one is. `describe_file` says what a file
refused as a model holds (an ONNX file named .pt, a checkpoint named .onnx), for this loader and the ONNX one.
"""

from __future__ import annotations

import io
import pickle
import zipfile
from pathlib import Path
from typing import Any

import torch
from torch import nn

from vinetrain.core.errors import VinetrainError
from vinetrain.core.io import atomic_write_bytes
from vinetrain.model import MODELS, build_model

FORMAT = "vinetrain-checkpoint-1"
_LEGACY_TORCH_MAGIC = b"\x80\x02"  # torch.save before the zip format: a pickle, protocol 2
# An ONNX ModelProto as ONNX writers serialise it: field 1 (ir_version, a small varint) first, then another
# ModelProto field: producer name or version, domain, model version, doc string, graph, opset import, metadata.
_ONNX_IR_TAG = 0x08
_ONNX_NEXT_TAGS = frozenset({0x12, 0x1A, 0x22, 0x28, 0x32, 0x3A, 0x42, 0x72})


def save_checkpoint(path: str | Path, checkpoint: dict[str, Any]) -> Path:
    buffer = io.BytesIO()
    torch.save({"format": FORMAT, **checkpoint}, buffer)
    return atomic_write_bytes(path, buffer.getvalue())


def _head(path: Path, size: int = 512) -> bytes:
    with path.open("rb") as handle:
        return handle.read(size)


def _is_torch_file(path: Path) -> bool:
    if not zipfile.is_zipfile(path):
        return _head(path, 2) == _LEGACY_TORCH_MAGIC
    try:
        with zipfile.ZipFile(path) as archive:
            return any(name.endswith("data.pkl") for name in archive.namelist())
    except zipfile.BadZipFile:  # an end record that looks right over a damaged directory
        return False


def is_onnx_file(path: str | Path) -> bool:
    """Whether the file starts as an ONNX model does (a cheap look at its first bytes, not a validation)."""
    head = _head(Path(path), 3)
    return len(head) == 3 and head[0] == _ONNX_IR_TAG and 0 < head[1] < 0x80 and head[2] in _ONNX_NEXT_TAGS


def describe_file(path: str | Path) -> str:
    """What a model file that is not of the expected kind holds, in words a user can act on."""
    path = Path(path)
    size = path.stat().st_size
    if size == 0:
        return "the file is empty (0 bytes): an interrupted copy or download?"
    if _is_torch_file(path):
        return "it is a PyTorch file; commands that take a model read checkpoints by their .pt suffix"
    if is_onnx_file(path):
        return "it looks like an ONNX model; commands that take a model read ONNX files by their .onnx suffix"
    if zipfile.is_zipfile(path):
        return "it is a zip archive but not a PyTorch file (no data.pkl inside)"
    head = _head(path)
    try:
        text = head.decode("utf-8")
    except UnicodeDecodeError:
        return f"it is a binary file of {size} bytes that is neither a PyTorch nor an ONNX model"
    first = text.strip().splitlines()[0][:60] if text.strip() else ""
    return f"it is a text file (starts with {first!r}), not a model"


def read_torch_file(path: str | Path, what: str, label: str | None = None) -> Any:
    """torch.load with weights_only=True (no code runs from the file); `what` names the expected content.

    The messages never suggest `weights_only=False`: a file that needs it holds pickled code, which vinetrain
    neither writes nor runs.
    """
    path = Path(path)
    label = label or str(path)
    if not path.is_file():
        raise VinetrainError(f"{label}: file not found")
    if not _is_torch_file(path):
        raise VinetrainError(f"{label}: not a PyTorch {what}: {describe_file(path)}")
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        raise VinetrainError(
            f"{label}: not a plain PyTorch {what}: it holds pickled Python objects, which vinetrain does not load "
            "(it reads tensors and plain values only, so a file cannot run code); save a state dict instead"
        ) from exc
    except Exception as exc:  # torch raises several types for damaged files
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise VinetrainError(f"{label}: a damaged PyTorch {what} ({reason[:200]})") from exc


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    path = Path(path)
    checkpoint = read_torch_file(path, "checkpoint")
    if not isinstance(checkpoint, dict) or checkpoint.get("format") != FORMAT:
        raise VinetrainError(f"{path}: not a vinetrain checkpoint (write one with `vinetrain train`)")
    if checkpoint.get("arch") not in MODELS:
        raise VinetrainError(f"{path}: unknown architecture {checkpoint.get('arch')!r}; known: {', '.join(MODELS)}")
    return checkpoint


def validation_metrics(checkpoint: dict[str, Any]) -> dict[str, float]:
    """Validation scores of these weights: measured after pruning when given, else the last epoch's row (for
    best.pt, the best epoch)."""
    if checkpoint.get("val_metrics"):
        return dict(checkpoint["val_metrics"])
    rows = checkpoint.get("metrics") or []
    if not rows:
        return {}
    return {key: rows[-1][key] for key in ("val_loss", "val_iou", "val_pixel_accuracy") if key in rows[-1]}


# --- pruned networks: the widths of every layer, so the network can be rebuilt without pickled modules ---------

def channel_spec(model: nn.Module) -> dict[str, list[int]]:
    """{module name: [in, out, groups]} of every conv and [features] of every BatchNorm in `model`."""
    spec: dict[str, list[int]] = {}
    for name, module in model.named_modules():
        if isinstance(module, nn.Conv2d):
            spec[name] = [module.in_channels, module.out_channels, module.groups]
        elif isinstance(module, nn.BatchNorm2d):
            spec[name] = [module.num_features]
    return spec


def _resized(module: nn.Module, widths: list[int]) -> nn.Module:
    if isinstance(module, nn.Conv2d):
        in_channels, out_channels, groups = widths
        return nn.Conv2d(in_channels, out_channels, module.kernel_size, module.stride, module.padding,
                         module.dilation, groups, module.bias is not None, module.padding_mode)
    return nn.BatchNorm2d(widths[0], module.eps, module.momentum, module.affine, module.track_running_stats)


def apply_channel_spec(model: nn.Module, spec: dict[str, list[int]]) -> nn.Module:
    """Resize `model`'s convs and BatchNorms in place to the widths of `spec` (a pruned network's shape)."""
    modules = dict(model.named_modules())
    for name, widths in spec.items():
        module = modules.get(name)
        expected = 3 if isinstance(module, nn.Conv2d) else 1
        if not isinstance(module, nn.Conv2d | nn.BatchNorm2d) or len(widths) != expected:
            raise VinetrainError(f"channel spec names {name!r}, which is no conv or BatchNorm of this network")
        parent_name, _, child = name.rpartition(".")
        setattr(modules[parent_name] if parent_name else model, child, _resized(module, widths))
    return model


def restore_model(checkpoint: dict[str, Any], path: str | Path, model: nn.Module | None = None) -> nn.Module:
    """The checkpoint's network with its weights; refuses weights that do not fit the stated architecture."""
    if model is None:
        model = build_model(checkpoint["arch"])
        if checkpoint.get("channels"):
            apply_channel_spec(model, checkpoint["channels"])
    try:
        model.load_state_dict(checkpoint["model"])
    except RuntimeError as exc:
        first = str(exc).splitlines()[1].strip() if "\n" in str(exc) else str(exc)
        raise VinetrainError(
            f"{path}: its weights do not fit the {checkpoint['arch']!r} architecture "
            f"(a checkpoint of another network?): {first}"
        ) from exc
    return model
