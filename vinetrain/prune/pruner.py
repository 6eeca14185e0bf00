"""Pruning itself (see the package doc): torch-pruning on a restored checkpoint, the report, the fine-tuning."""

from __future__ import annotations

import copy
import io
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from rich.table import Table
from torch import nn

from vinetrain.core.config import load_config
from vinetrain.core.device import resolve_device
from vinetrain.core.errors import VinetrainError
from vinetrain.core.io import check_data_folder, check_outputs, require_suffix, write_json
from vinetrain.core.progress import console
from vinetrain.core.run import RunOptions
from vinetrain.dataset.segmentation import SegmentationDataset
from vinetrain.evaluate import score_images
from vinetrain.export import graph
from vinetrain.export.metadata import sha256_of
from vinetrain.model.checkpoint import channel_spec, load_checkpoint, load_network, restore_model, save_checkpoint
from vinetrain.model.info import count_macs, count_parameters
from vinetrain.prune.settings import SOURCE, PruneSettings
from vinetrain.runtime.metadata import checkpoint_threshold
from vinetrain.runtime.timing import ort_latency
from vinetrain.runtime.torch_predictor import TorchPredictor


@dataclass(frozen=True)
class PruneResult:
    path: Path
    report: dict[str, Any]  # {"before": {...}, "after": {...}, "method", "ratio", ...}
    report_path: Path


def prune(checkpoint: str | Path, out: str | Path, settings: PruneSettings = PruneSettings(),
          data: str | Path | None = None, run: RunOptions | None = None) -> PruneResult:
    """Prune checkpoint `checkpoint` into `out` (a .pt checkpoint); `data` (a DS) for fine-tuning and val IoU. The
    run options' device is the fine-tuning's."""
    run = run or RunOptions()
    checkpoint, out = Path(checkpoint), Path(out)
    _check_paths(checkpoint, out, data, settings, run.overwrite)
    state, original, input_size = load_network(checkpoint)
    threshold = checkpoint_threshold(state)

    # Pruned first, on a copy, so that a ratio it cannot reach is refused before the network is measured.
    model = copy.deepcopy(original)
    zeros: dict[str, torch.Tensor] = {}
    channels_removed = None
    if settings.method == "structured":
        channels_removed = _prune_channels(model, input_size, settings)
    else:
        zeros = _prune_weights(model, settings.ratio)
    before = _measure(original, state, data, threshold, settings)
    pruned = _as_checkpoint(model, state, settings, checkpoint)
    rows: list[dict] = []
    if settings.finetune_epochs:
        assert data is not None  # _check_paths refused fine-tuning without data
        model, rows = _finetune(pruned, state, data, out, settings, run.device)
        if settings.method == "unstructured":
            _reapply_zeros(model, zeros)
        pruned = _as_checkpoint(model, state, settings, checkpoint, rows)
    model.eval()
    after = _measure(model, pruned, data, threshold, settings)
    pruned["val_metrics"] = {"val_iou": after["val_iou"], "val_pixel_accuracy": after["val_pixel_accuracy"]} \
        if after["val_iou"] is not None else {}
    report = {"source": str(checkpoint), "method": settings.method, "ratio": settings.ratio,
              "channels_removed": channels_removed, "finetune_epochs": settings.finetune_epochs,
              "before": before, "after": after}
    pruned["pruning"] = report
    save_checkpoint(out, pruned)
    written = write_json(report_path(out), report)
    return PruneResult(path=out, report=report, report_path=written)


def report_path(out: Path) -> Path:
    return out.with_name(f"{out.stem}.report.json")


def finetune_run(out: Path) -> Path:
    return out.with_name(f"{out.stem}.finetune")


def _check_paths(checkpoint: Path, out: Path, data: str | Path | None, settings: PruneSettings,
                 overwrite: bool) -> None:
    require_suffix("-o", out, ".pt")
    check_outputs({"-o": out, "the report": report_path(out),
                   "the fine-tuning run": finetune_run(out) if settings.finetune_epochs else None},
                  [checkpoint, data], overwrite, folders=("the fine-tuning run",))
    if settings.finetune_epochs and data is None:
        raise VinetrainError("--finetune-epochs needs --data: fine-tuning trains on a data set")
    check_data_folder(data)


# --- pruning -----------------------------------------------------------------------------------------------

def _output_layers(model: nn.Module) -> list[nn.Module]:
    """The 1-channel classifiers: pruning them would change the output."""
    return [m for m in model.modules() if isinstance(m, nn.Conv2d) and m.out_channels == 1]


def _kept_channels(channels: int, ratio: float, round_to: int) -> int:
    """Channels a group keeps: the share 1 - ratio, rounded down to a multiple of round_to, never below one block
    of round_to (or the group's own width). torch-pruning's round_to rounds a small group down to zero channels
    and then skips it as over-pruned, so its whole width stayed: the higher the ratio, the more groups kept whole
    (MACs 0.20x at ratio 0.7, 0.58x at 0.95, 1.00x at 0.99)."""
    return max(min(channels, round_to), int(channels * (1 - ratio)) // round_to * round_to)


def _prune_channels(model: nn.Module, input_size: tuple[int, int], settings: PruneSettings) -> float:
    """Structured pruning in place; returns the share of the prunable channels removed. A ratio beyond the share
    that can go, each group keeping one block of round_to, is refused before anything is pruned."""
    import torch_pruning

    graph = torch_pruning.DependencyGraph().build_dependency(model, example_inputs=torch.rand(1, 3, *input_size))
    importance = torch_pruning.importance.BNScaleImportance()
    # Every group is scored on the intact network, before any is pruned, as torch-pruning's MetaPruner does.
    groups = [(group[0].dep.target.module, group[0].dep.handler, importance(group))
              for group in graph.get_all_groups(ignored_layers=_output_layers(model))]
    groups = [(module, handler, scores) for module, handler, scores in groups
              if scores is not None]  # None: no BatchNorm in the group to score it by, so it is kept whole
    widths = sum(len(scores) for _, _, scores in groups)
    reachable = 1 - sum(min(len(scores), settings.round_to) for _, _, scores in groups) / widths
    if settings.ratio > reachable:
        raise VinetrainError(f"{SOURCE}: ratio {settings.ratio} cannot be reached with round_to "
                             f"{settings.round_to}: each layer keeps at least one block of {settings.round_to} "
                             f"channels, so at most {reachable:.3f} of the channels can go; lower the ratio "
                             "or round_to")
    kept = 0
    for module, handler, scores in groups:
        keep = _kept_channels(len(scores), settings.ratio, settings.round_to)
        kept += keep
        if keep < len(scores):
            weakest = torch.argsort(scores)[: len(scores) - keep].tolist()
            graph.get_pruning_group(module, handler, weakest).prune()
    return 1 - kept / widths


def _convs(model: nn.Module) -> dict[str, nn.Conv2d]:
    return {name: m for name, m in model.named_modules() if isinstance(m, nn.Conv2d)}


def _prune_weights(model: nn.Module, ratio: float) -> dict[str, torch.Tensor]:
    """Global L1 pruning of conv weights, made permanent; returns the kept-weight masks by module name."""
    from torch.nn.utils import prune as torch_prune

    convs = _convs(model)
    torch_prune.global_unstructured([(m, "weight") for m in convs.values()],
                                    pruning_method=torch_prune.L1Unstructured, amount=ratio)
    masks = {}
    for name, module in convs.items():
        masks[name] = module.get_buffer("weight_mask").detach().clone()
        torch_prune.remove(module, "weight")
    return masks


def _reapply_zeros(model: nn.Module, masks: dict[str, torch.Tensor]) -> None:
    """Fine-tuning regrows pruned weights; zero them again (prune, fine-tune, prune once more with the same mask)."""
    with torch.no_grad():
        for name, module in _convs(model).items():
            module.weight.mul_(masks[name].to(module.weight.device))


def _sparsity(model: nn.Module) -> float:
    weights = [m.weight for m in model.modules() if isinstance(m, nn.Conv2d)]
    total = sum(w.numel() for w in weights)
    return float(sum((w == 0).sum().item() for w in weights) / total)


def _as_checkpoint(model: nn.Module, source: dict[str, Any], settings: PruneSettings, path: Path,
                   rows: list[dict] | None = None) -> dict[str, Any]:
    state = {
        "arch": source["arch"],
        "model": {k: v.detach().cpu() for k, v in model.state_dict().items()},
        "config": source.get("config", {}),
        "data": source.get("data", ""),
        "input_size": list(source["input_size"]),
        "epoch": len(rows) if rows else source.get("epoch", 0),
        "metrics": rows if rows else list(source.get("metrics", [])),
        "source_sha256": sha256_of(path),
        **({"members": source["members"]} if source.get("members") else {}),
    }
    if settings.method == "structured":
        state["channels"] = channel_spec(model)
    return state


def _finetune(pruned: dict[str, Any], source: dict[str, Any], data: str | Path, out: Path,
              settings: PruneSettings, device: str) -> tuple[nn.Module, list[dict]]:
    from vinetrain.train.config import TrainConfig
    from vinetrain.train.loop import train

    config = dict(source.get("config", {}))
    lr = settings.finetune_lr if settings.finetune_lr is not None else config.get("lr", 1e-3)
    overrides = {**config, "epochs": settings.finetune_epochs, "lr": lr, "pretrained": "none",
                 "freeze_backbone_epochs": 0, "max_minutes": None, "patience": settings.finetune_epochs + 1}
    run = finetune_run(out)
    with tempfile.TemporaryDirectory(prefix="vinetrain-prune-") as folder:
        start = save_checkpoint(Path(folder) / "pruned.pt", pruned)
        result = train(data, run, load_config(TrainConfig, overrides=overrides), RunOptions(device, overwrite=True),
                       start_from=start,
                       on_interrupt=f"fine-tuning stopped and {out} was not written; run the command again to prune "
                       "and fine-tune from the start")
    best = load_checkpoint(result.best)
    return restore_model(best, result.best), list(best["metrics"])


# --- the report --------------------------------------------------------------------------------------------

def _measure(model: nn.Module, state: dict[str, Any], data: str | Path | None, threshold: float,
             settings: PruneSettings) -> dict[str, Any]:
    input_size = tuple(state["input_size"])
    buffer = io.BytesIO()
    torch.save(model.state_dict(), buffer)
    figures: dict[str, Any] = {
        "parameters": count_parameters(model),
        "macs": count_macs(model, *input_size),
        "file_mb": len(buffer.getvalue()) / 1e6,  # weights only, as `vinetrain prune` writes them
        "sparsity": _sparsity(model),
        "val_iou": None,
        "val_pixel_accuracy": None,
        "ort_latency_ms": None,
    }
    if data is not None:
        dataset = SegmentationDataset(data, "val")
        if len(dataset):
            predictor = TorchPredictor(model, state["arch"], input_size, resolve_device("cpu"))
            ious, accuracies = score_images(predictor, dataset, threshold)
            figures["val_iou"] = float(np.nanmean(ious)) if not np.isnan(ious).all() else None
            figures["val_pixel_accuracy"] = float(accuracies.mean())
    if settings.latency_runs:
        exported = graph.optimize(graph.to_onnx(model, input_size, 17, False)).SerializeToString()
        figures["ort_latency_ms"] = ort_latency(exported, input_size, runs=settings.latency_runs).p50_ms
    return figures


def print_report(result: PruneResult) -> None:
    before, after = result.report["before"], result.report["after"]
    removed = result.report["channels_removed"]
    reached = f", {removed:.3f} of the channels removed" if removed is not None else ""
    table = Table(title=f"{result.report['method']} pruning, ratio {result.report['ratio']}{reached} "
                        f"({result.report['finetune_epochs']} fine-tuning epochs): {result.path}")
    for name in ("", "before", "after", "after / before"):
        table.add_column(name, justify="right")

    def row(label: str, key: str, fmt: str) -> None:
        a, b = before[key], after[key]
        ratio = f"{b / a:.3f}" if isinstance(a, int | float) and isinstance(b, int | float) and a else ""
        table.add_row(label, "n/a" if a is None else format(a, fmt), "n/a" if b is None else format(b, fmt), ratio)

    row("parameters", "parameters", ",")
    row("MACs", "macs", ",")
    row("file (MB)", "file_mb", ".2f")
    row("sparsity", "sparsity", ".3f")
    row("val IoU", "val_iou", ".3f")
    row("val pixel accuracy", "val_pixel_accuracy", ".3f")
    row("ORT latency p50 (ms)", "ort_latency_ms", ".2f")
    console.print(table)
    console.print(f"report: {result.report_path}")
