"""`vinetrain export` (and `vinetrain prune`): a checkpoint -> a smaller or an ONNX model."""

from __future__ import annotations

from pathlib import Path

import typer

from vinetrain.cli import common
from vinetrain.core.config import SettingsInput
from vinetrain.export.settings import ExportSettings
from vinetrain.prune.settings import PruneSettings


def register(app: typer.Typer) -> None:
    common.command(app, "prune", prune_command)
    common.command(app, "export", export_command)


@common.settings_options(PruneSettings, panel="Pruning settings")
def prune_command(
    checkpoint: Path = typer.Argument(..., help="Checkpoint from `vinetrain train`."),
    out: Path = typer.Option(..., "-o", "--out", help="Pruned checkpoint to write (.pt); the report goes beside "
                             "it as OUT.report.json."),
    data: Path = typer.Option(None, "--data", help="Data set for fine-tuning and the validation IoU."),
    device: str = typer.Option("auto", help="Device for fine-tuning: auto, cpu, cuda or cuda:N."),
    overwrite: bool = typer.Option(False, help="Replace OUT if it exists."),
    settings: SettingsInput = common.SETTINGS,
) -> None:
    """Prune a trained network (channels with torch-pruning, or weights to zero), optionally fine-tune it, and
    report parameters, MACs, size, sparsity, validation IoU and ONNX Runtime latency before and after.

    The result is a vinetrain checkpoint that evaluate, export and bench take unchanged.
    """
    from vinetrain.prune.pruner import print_report, prune

    print_report(prune(checkpoint, out, settings.build(), data, overwrite=overwrite, device=device))


@common.settings_options(ExportSettings, panel="Export settings")
def export_command(
    checkpoint: Path = typer.Argument(..., help="Checkpoint from `vinetrain train` or `vinetrain prune`."),
    out: Path = typer.Option(..., "-o", "--out", help="ONNX file to write."),
    data: Path = typer.Option(None, "--data", help="Data set (from `vinetrain build-dataset`) whose frames check "
                              "parity and calibrate INT8 (required by --int8; random frames otherwise)."),
    overwrite: bool = typer.Option(False, help="Replace OUT if it exists."),
    settings: SettingsInput = common.SETTINGS,
) -> None:
    """Export to ONNX (sigmoid output, RGB in [0, 1] in, ImageNet normalisation inside), optionally in FP16 or
    INT8, and check that the file computes what PyTorch computes.

    The parity check runs on every export: over its limits (FP32: max abs difference 1e-4 and mask IoU 0.999;
    FP16: IoU 0.99; INT8: IoU 0.97) the export fails and the file is kept as OUT.rejected.onnx.
    """
    from vinetrain.export.exporter import export

    result = export(checkpoint, out, data, settings.build(), overwrite=overwrite)
    for check in (result.parity, *result.other_parity):
        typer.echo(check.summary())
    mode = f", {result.metadata['fp16_mode']} mode" if result.metadata["fp16_mode"] else ""
    typer.echo(f"wrote {result.path} ({result.size_mb:.2f} MB, {result.metadata['precision']}{mode})")
