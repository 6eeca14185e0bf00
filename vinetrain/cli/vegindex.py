"""Command `vegindex`: vegetation index maps on the canopy the network segments (the paper's vegetation assessment)."""

from __future__ import annotations

from pathlib import Path

import typer

from vinetrain.cli import common
from vinetrain.core.config import SettingsInput
from vinetrain.core.run import RunOptions
from vinetrain.vegindex import VegindexSettings


def register(app: typer.Typer) -> None:
    common.command(app, "vegindex", vegindex_command)


@common.settings_options(VegindexSettings, panel="Index settings")
def vegindex_command(
    model: Path = common.model_option("that segments the canopy", required=True),
    images: Path = typer.Option(..., "--images", help="Folder of RGB images."),
    out: Path = common.out_option("Folder to write: STEM.png per image and stats.csv."),
    overwrite: bool = common.overwrite_option(),
    device: str = common.device_option(),
    settings: SettingsInput = common.SETTINGS,
) -> None:
    """Map a vegetation index on the canopy pixels of each image (outliers clipped to the 2nd-98th percentile,
    min-max scaled, the rest dimmed grey) and write the raw index's statistics per image to stats.csv."""
    from vinetrain.vegindex import vegindex

    chosen = settings.build()
    rows = vegindex(model, images, out, chosen, RunOptions(device, overwrite))
    shares = [float(r["canopy_share"]) for r in rows]  # type: ignore[arg-type]
    bare = sum(r["mean"] is None for r in rows)
    typer.echo(f"wrote {len(rows)} {chosen.index} maps and stats.csv to {out} (mean canopy share "
               f"{100 * sum(shares) / len(shares):.1f}%, {bare} images without canopy)")
