"""`vinetrain bench` and `vinetrain bench-table`: the paper's device table, measured here and merged across boards."""

from __future__ import annotations

from pathlib import Path

import typer

from vinetrain.bench.run import BenchSettings
from vinetrain.cli import common
from vinetrain.core.config import SettingsInput


def register(app: typer.Typer) -> None:
    common.command(app, "bench", bench_command)
    common.command(app, "bench-table", bench_table_command)


def _check(json_path: Path | None, markdown: Path | None, plot: Path | None, inputs: list[Path | None],
           overwrite: bool) -> None:
    """The outputs, before any work: none may be an input or another output, nor exist unless `overwrite`; each
    named for what it is, and matplotlib there for --plot."""
    from vinetrain.core.figures import check_figure_path
    from vinetrain.core.io import check_outputs, require_suffix

    check_outputs({"--json": json_path, "--markdown": markdown, "--plot": plot}, inputs, overwrite)
    for flag, path, suffix in (("--json", json_path, ".json"), ("--markdown", markdown, ".md")):
        if path is not None:
            require_suffix(flag, path, suffix)
    check_figure_path("--plot", plot)


def _outputs(rows: list[dict], json_path: Path | None, markdown: Path | None, plot: Path | None,
             compare_paper: bool) -> None:
    from vinetrain.bench import table

    for path, write in ((json_path, lambda p: table.write_rows(p, rows)),
                        (markdown, lambda p: table.write_markdown(p, rows, compare_paper)),
                        (plot, lambda p: table.plot(p, rows, compare_paper))):
        if path is not None:
            typer.echo(f"wrote {write(path)}")


def _show(rows: list[dict], compare_paper: bool) -> None:
    from rich.table import Table

    from vinetrain.bench.table import COLUMNS, layout
    from vinetrain.core.progress import console

    body, footnotes = layout(rows, compare_paper)
    table = Table(title="vinetrain bench (Table I layout; GO: graph optimisation, WP: weight precision)")
    for name in COLUMNS:
        table.add_column(name, justify="left" if name in ("Device", "Provider", "Model", "Energy source") else "right")
    for cells in body:
        table.add_row(*cells)
    console.print(table)
    for line in footnotes:
        console.print(line, markup=False)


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
    from vinetrain.bench.run import bench

    chosen = settings.build()
    meter_log = Path(chosen.energy.removeprefix("csv:")) if chosen.energy.startswith("csv:") else None
    _check(json_path, markdown, plot, [*(models or []), torch_checkpoint, meter_log, data], overwrite)
    rows = [row.as_dict() for row in bench(models or [], chosen, torch_checkpoint, device, data=data)]
    _show(rows, compare_paper)
    _outputs(rows, json_path, markdown, plot, compare_paper)


def bench_table_command(
    files: list[Path] = typer.Argument(..., help="JSON files of `vinetrain bench --json`, one per board."),
    markdown: Path = typer.Option(..., "--markdown", help="Markdown table to write."),
    plot: Path = typer.Option(None, "--plot", help="Also a bar chart (PNG) of latency and size per row."),
    compare_paper: bool = typer.Option(False, help="Add the paper's Table I rows."),
    overwrite: bool = common.overwrite_option(),
) -> None:
    """Merge the rows measured on several boards into one Table I, sorted by device."""
    from vinetrain.bench.table import merge

    _check(None, markdown, plot, list(files), overwrite)
    rows = merge(files)
    _show(rows, compare_paper)
    _outputs(rows, None, markdown, plot, compare_paper)
