"""Which torch device a job runs on: `auto`, `cpu`, `cuda` or `cuda:N`."""

from __future__ import annotations

import torch

from vinetrain.core.errors import VinetrainError

DEVICES = ("auto", "cpu", "cuda")


def resolve_device(choice: str) -> torch.device:
    """'auto' picks CUDA when available; asking for CUDA without a GPU is an error rather than a silent CPU run."""
    if choice not in DEVICES and not choice.startswith("cuda:"):
        raise VinetrainError(f"--device {choice!r}: choose one of {', '.join(DEVICES)} (or cuda:N)")
    if choice == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if choice.startswith("cuda") and not torch.cuda.is_available():
        raise VinetrainError(f"--device {choice}: no CUDA GPU is available to PyTorch here; use --device cpu or auto")
    try:
        return torch.device(choice)
    except RuntimeError as exc:
        raise VinetrainError(f"--device {choice!r}: not a device name ({exc})") from exc
