"""`vinetrain bench` and `vinetrain bench-table`: the paper's device table, measured here and merged across boards."""

from __future__ import annotations

from pathlib import Path

import typer

from vinetrain.bench.run import BenchSettings
from vinetrain.cli import common
from vinetrain.core.config import SettingsInput
from vinetrain.core.run import RunOptions


def register(app: typer.Typer) -> None:
    common.command(app, "bench", bench_command)
    common.command(app, "bench-table", bench_table_command)


@common.settings_options(BenchSettings, panel="Benchmark settings")
def bench_command(
    models: list[Path] = typer.Argument(None, help="ONNX files from `vinetrain export` (or checkpoints, exported to "
                                        "a temporary FP32 file first)."),
    torch_checkpoint: Path = typer.Option(None, "--torch", help="Also time this checkpoint in PyTorch eager (GO N)."),
    device: str = common.device_option("the PyTorch row (--torch)"),
    data: Path = typer.Option(None, "--data", help="Data set (from `vinetrain build-dataset`): each row's test IoU "
                              "on its test split and, with --torch, each row's parity against PyTorch on its frames "
                              "(the limits of `vinetrain export`)."),
    json_path: Path = typer.Option(None, "--json", help="Write the rows as JSON (for `vinetrain bench-table`)."),
    markdown: Path = typer.Option(None, "--markdown", help="Write the rows as a Markdown table laid out like the "
                                  "paper's Table I."),
    plot: Path = typer.Option(None, "--plot", help="Write a bar chart (PNG) of latency and size per row."),
    compare_paper: bool = typer.Option(False, help="Add the paper's Table I rows to the table and the plot."),
    overwrite: bool = common.overwrite_option(),
    settings: SettingsInput = common.SETTINGS,
) -> None:
    """Latency (mean +- std, p50, p90), throughput, energy per inference (measured, never estimated), size,
    peak memory, and achieved GFLOP/s against the CPU's peak, of each model on this device: one row per runtime,
    provider, graph optimisation and compute precision (GO N: PyTorch eager and ONNX Runtime without optimisation;
    GO Y: ONNX Runtime with every optimisation on each provider, and OpenVINO in fp32, bf16 or int8).
    """
    from vinetrain.bench.outputs import check_files, print_table, write_files
    from vinetrain.bench.run import bench

    chosen, run = settings.build(), RunOptions(device, overwrite)
    check_files(json_path, markdown, plot, [*(models or []), torch_checkpoint, chosen.meter_log, data], overwrite)
    rows = [row.as_dict() for row in bench(models or [], chosen, run, torch_checkpoint=torch_checkpoint, data=data)]
    print_table(rows, compare_paper, run.console)
    for path in write_files(rows, json_path, markdown, plot, compare_paper):
        typer.echo(f"wrote {path}")


def bench_table_command(
    files: list[Path] = typer.Argument(..., help="JSON files of `vinetrain bench --json`, one per board."),
    markdown: Path = typer.Option(..., "--markdown", help="Markdown table to write."),
    plot: Path = typer.Option(None, "--plot", help="Also a bar chart (PNG) of latency and size per row."),
    compare_paper: bool = typer.Option(False, help="Add the paper's Table I rows."),
    overwrite: bool = common.overwrite_option(),
) -> None:
    """Merge the rows measured on several boards into one Table I, sorted by device."""
    from vinetrain.bench.outputs import check_files, print_table, write_files
    from vinetrain.bench.table import merge
    from vinetrain.core.progress import console

    check_files(None, markdown, plot, files, overwrite)
    rows = merge(files)
    print_table(rows, compare_paper, console)
    for path in write_files(rows, None, markdown, plot, compare_paper):
        typer.echo(f"wrote {path}")
