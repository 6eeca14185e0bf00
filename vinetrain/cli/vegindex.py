"""Command `vegindex`: vegetation index maps on the canopy the network segments (the paper's vegetation assessment)."""

from __future__ import annotations

from pathlib import Path

import typer

from vinetrain.cli import common
from vinetrain.core.config import SettingsInput
from vinetrain.vegindex import VegindexSettings


def register(app: typer.Typer) -> None:
    common.command(app, "vegindex", vegindex_command)


@common.settings_options(VegindexSettings, panel="Index settings")
def vegindex_command(
    model: Path = typer.Option(..., "--model", help="Checkpoint or ONNX file that segments the canopy."),
    images: Path = typer.Option(..., "--images", help="Folder of RGB images."),
    out: Path = typer.Option(..., "--out", help="Folder to write: STEM.png per image and stats.csv."),
    overwrite: bool = typer.Option(False, help="Replace OUT if it exists and is not empty."),
    device: str = typer.Option("auto", help="auto, cpu, cuda or cuda:N."),
    settings: SettingsInput = common.SETTINGS,
) -> None:
    """Map a vegetation index on the canopy pixels of each image (outliers clipped to the 2nd-98th percentile,
    min-max scaled, the rest dimmed grey) and write the raw index's statistics per image to stats.csv."""
    from vinetrain.vegindex import vegindex

    index = settings.build().index
    rows = vegindex(model, images, out, index=index, overwrite=overwrite, device=device)
    shares = [float(r["canopy_share"]) for r in rows]  # type: ignore[arg-type]
    bare = sum(r["mean"] is None for r in rows)
    typer.echo(f"wrote {len(rows)} {index} maps and stats.csv to {out} (mean canopy share "
               f"{100 * sum(shares) / len(shares):.1f}%, {bare} images without canopy)")
