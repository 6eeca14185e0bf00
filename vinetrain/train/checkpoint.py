"""Checkpoints: plain dicts of tensors and Python values, so `torch.load(..., weights_only=True)` reads them.

    format, arch, model (state dict), config (TrainConfig as a dict), data (data-set path), input_size [H, W],
    epoch (epochs completed), metrics (one row per epoch), early_stopping, stopped (why training ended, or ""),
    optimizer, scheduler, scaler (their state dicts; scheduler and scaler may be None)
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import torch
from torch import nn

from vinetrain.errors import VinetrainError
from vinetrain.io import atomic_write_bytes
from vinetrain.model import MODELS, build_model

FORMAT = "vinetrain-checkpoint-1"


def save_checkpoint(path: str | Path, checkpoint: dict[str, Any]) -> Path:
    buffer = io.BytesIO()
    torch.save({"format": FORMAT, **checkpoint}, buffer)
    return atomic_write_bytes(path, buffer.getvalue())


def read_torch_file(path: str | Path, what: str, label: str | None = None) -> Any:
    """torch.load with weights_only=True (no code runs from the file); `what` names the expected content."""
    path = Path(path)
    label = label or str(path)
    if not path.is_file():
        raise VinetrainError(f"{label}: file not found")
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises several types for foreign or corrupt files
        raise VinetrainError(f"{label}: not a readable PyTorch {what} ({exc})") from exc


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    path = Path(path)
    checkpoint = read_torch_file(path, "checkpoint")
    if not isinstance(checkpoint, dict) or checkpoint.get("format") != FORMAT:
        raise VinetrainError(f"{path}: not a vinetrain checkpoint (write one with `vinetrain train`)")
    if checkpoint.get("arch") not in MODELS:
        raise VinetrainError(f"{path}: unknown architecture {checkpoint.get('arch')!r}; known: {', '.join(MODELS)}")
    return checkpoint


def restore_model(checkpoint: dict[str, Any], path: str | Path, model: nn.Module | None = None) -> nn.Module:
    """The checkpoint's network with its weights; refuses weights that do not fit the stated architecture."""
    model = model if model is not None else build_model(checkpoint["arch"])
    try:
        model.load_state_dict(checkpoint["model"])
    except RuntimeError as exc:
        first = str(exc).splitlines()[1].strip() if "\n" in str(exc) else str(exc)
        raise VinetrainError(
            f"{path}: its weights do not fit the {checkpoint['arch']!r} architecture "
            f"(a checkpoint of another network?): {first}"
        ) from exc
    return model
