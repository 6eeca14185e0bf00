"""Which device a job runs on: `auto`, `cpu`, `cuda` or `cuda:N`. Checkpoints run on the torch device
`resolve_device` gives; ONNX files on the ONNX Runtime providers of `vinetrain.runtime.sessions.onnx_providers`."""

from __future__ import annotations

from typing import TYPE_CHECKING

from vinetrain.core.errors import VinetrainError

if TYPE_CHECKING:
    import torch

DEVICES = ("auto", "cpu", "cuda")


def check_device_name(choice: str) -> None:
    if choice not in DEVICES and not (choice.startswith("cuda:") and choice[5:].isdigit()):
        raise VinetrainError(f"--device {choice!r}: choose one of {', '.join(DEVICES)} (or cuda:N)")


def resolve_device(choice: str) -> torch.device:
    """'auto' picks CUDA when available; asking for CUDA without a GPU is an error rather than a silent CPU run."""
    import torch

    check_device_name(choice)
    if choice == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if choice.startswith("cuda") and not torch.cuda.is_available():
        raise VinetrainError(f"--device {choice}: no CUDA GPU is available to PyTorch here; use --device cpu or auto")
    try:
        return torch.device(choice)
    except RuntimeError as exc:
        raise VinetrainError(f"--device {choice!r}: not a device name ({exc})") from exc
