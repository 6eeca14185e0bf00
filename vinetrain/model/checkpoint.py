"""Checkpoints: plain dicts of tensors and Python values, so `torch.load(..., weights_only=True)` reads them.

    format, arch, model (state dict), config (TrainConfig as a dict), data (data-set path), input_size [H, W],
    epoch (epochs completed), metrics (one row per epoch), early_stopping, stopped (why training ended, or ""),
    optimizer, scheduler, scaler (their state dicts; scheduler and scaler may be None)
    channels (optional): the layer widths of a pruned network, from `channel_spec`; absent for a full one
    val_metrics (optional): validation IoU / pixel accuracy of these weights, e.g. measured after pruning
    members (optional): N networks of `arch` whose mean probability is the output (model.ensemble), their
        weights under members.I.; absent for one
    trained_model, average_updates (last.pt of a run with ema_epochs): the weights as trained, which a resumed run
        goes on training, and the moving average's update count; "model" is then that average

Every later stage (evaluate, prune, export, bench, control) reads checkpoints through `load_checkpoint` and
`restore_model`, so a pruned checkpoint is taken everywhere a trained one is.
"""

from __future__ import annotations

import io
import pickle
from pathlib import Path
from typing import Any

import torch
from torch import nn

from vinetrain.core.errors import VinetrainError
from vinetrain.core.io import atomic_write_bytes
from vinetrain.core.model_files import describe_file, is_torch_file
from vinetrain.model import MODEL_NAMES
from vinetrain.model.ensemble import MeanOfNetworks
from vinetrain.model.registry import build_model

FORMAT = "vinetrain-checkpoint-1"


def save_checkpoint(path: str | Path, checkpoint: dict[str, Any]) -> Path:
    buffer = io.BytesIO()
    torch.save({"format": FORMAT, **checkpoint}, buffer)
    return atomic_write_bytes(path, buffer.getvalue())


def read_torch_file(path: str | Path, what: str, label: str | None = None) -> Any:
    """torch.load with weights_only=True (no code runs from the file); `what` names the expected content.

    The messages never suggest `weights_only=False`: a file that needs it holds pickled code, which vinetrain
    neither writes nor runs.
    """
    path = Path(path)
    label = label or str(path)
    if not path.is_file():
        raise VinetrainError(f"{label}: file not found")
    if not is_torch_file(path):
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
    if checkpoint.get("arch") not in MODEL_NAMES:
        raise VinetrainError(f"{path}: unknown architecture {checkpoint.get('arch')!r}; "
                             f"known: {', '.join(MODEL_NAMES)}")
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
        # A Conv2d's kernel size, stride, padding and dilation are pairs, which torch types tuple[int, ...].
        return nn.Conv2d(in_channels, out_channels, module.kernel_size, module.stride,  # type: ignore[arg-type]
                         module.padding, module.dilation, groups, module.bias is not None,  # type: ignore[arg-type]
                         module.padding_mode)
    assert isinstance(module, nn.BatchNorm2d)  # a pruned model resizes its convs and their BatchNorms only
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


def build_network(arch: str, members: int = 1) -> nn.Module:
    """A fresh `arch` network, or `members` of them whose mean probability is the output."""
    return build_model(arch) if members == 1 else MeanOfNetworks([build_model(arch) for _ in range(members)])


def restore_model(checkpoint: dict[str, Any], path: str | Path, model: nn.Module | None = None) -> nn.Module:
    """The checkpoint's network with its weights; refuses weights that do not fit the stated architecture."""
    if model is None:
        model = build_network(checkpoint["arch"], int(checkpoint.get("members", 1)))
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


def load_network(path: str | Path) -> tuple[dict[str, Any], nn.Module, tuple[int, int]]:
    """(checkpoint, its network in eval mode, its input size (height, width)): what prune and export start from."""
    checkpoint = load_checkpoint(path)
    return checkpoint, restore_model(checkpoint, path).eval(), tuple(checkpoint["input_size"])


def mean_of_checkpoints(checkpoints: list[dict[str, Any]]) -> dict[str, Any]:
    """One checkpoint of the networks of `checkpoints` (one architecture and input size), their mean probability
    its output; the first's config, data and training record stand for the whole."""
    first = checkpoints[0]
    for other in checkpoints[1:]:
        for key in ("arch", "input_size"):
            if other[key] != first[key]:
                raise VinetrainError(f"networks to average differ in {key}: {first[key]!r} and {other[key]!r}")
    if any(c.get("channels") or c.get("members") for c in checkpoints):
        raise VinetrainError("networks to average must be whole single networks (not pruned, not averages)")
    weights = {f"members.{i}.{key}": value for i, c in enumerate(checkpoints) for key, value in c["model"].items()}
    return {**first, "model": weights, "members": len(checkpoints)}
