"""`vinetrain export` (and `vinetrain prune`): a checkpoint -> a smaller or an ONNX model."""

from __future__ import annotations

from pathlib import Path

import typer

from vinetrain.cli import common
from vinetrain.core.config import SettingsInput
from vinetrain.core.run import RunOptions
from vinetrain.export.settings import ExportSettings
from vinetrain.prune.settings import PruneSettings


def register(app: typer.Typer) -> None:
    common.command(app, "prune", prune_command)
    common.command(app, "export", export_command)


@common.settings_options(PruneSettings, panel="Pruning settings")
def prune_command(
    model_positional: Path = common.old_positional(),
    model: Path = common.model_option("to prune (a checkpoint)"),
    out: Path = common.out_option("Pruned checkpoint to write (.pt); the report goes beside it as OUT.report.json."),
    data: Path = typer.Option(None, "--data", help="Data set for fine-tuning and the validation IoU."),
    device: str = common.device_option("fine-tuning"),
    overwrite: bool = common.overwrite_option(),
    settings: SettingsInput = common.SETTINGS,
) -> None:
    """Prune a trained network (channels with torch-pruning, or weights to zero), optionally fine-tune it, and
    report parameters, MACs, size, sparsity, validation IoU and ONNX Runtime latency before and after.

    The result is a vinetrain checkpoint that evaluate, export and bench take unchanged.
    """
    from vinetrain.prune.pruner import print_report, prune

    checkpoint = common.given_model(model, model_positional)
    print_report(prune(checkpoint, out, settings.build(), data, RunOptions(device, overwrite)))


@common.settings_options(ExportSettings, panel="Export settings")
def export_command(
    model_positional: Path = common.old_positional(),
    model: Path = common.model_option("to export (a checkpoint of `vinetrain train` or `vinetrain prune`)"),
    out: Path = common.out_option("ONNX file to write."),
    data: Path = typer.Option(None, "--data", help="Data set (from `vinetrain build-dataset`) whose frames check "
                              "parity and calibrate INT8 (required by --int8; random frames otherwise)."),
    overwrite: bool = common.overwrite_option(),
    settings: SettingsInput = common.SETTINGS,
) -> None:
    """Export to ONNX (sigmoid output, RGB in [0, 1] in, ImageNet normalisation inside), optionally in FP16 or
    INT8, and check that the file computes what PyTorch computes.

    The parity check runs on every export: over its limits (FP32: max abs difference 1e-4 and mask IoU 0.999;
    FP16: IoU 0.99; INT8: IoU 0.97) the export fails and the file is kept as OUT.rejected.onnx.
    """
    from vinetrain.export.exporter import export

    result = export(common.given_model(model, model_positional), out, data, settings.build(),
                    RunOptions(overwrite=overwrite))
    for check in (result.parity, *result.other_parity):
        typer.echo(check.summary())
    mode = f", {result.metadata['fp16_mode']} mode" if result.metadata["fp16_mode"] else ""
    typer.echo(f"wrote {result.path} ({result.size_mb:.2f} MB, {result.metadata['precision']}{mode})")
