"""`vinetrain synth`: the built-in synthetic vineyard."""

from __future__ import annotations

from pathlib import Path

import typer

from vinetrain.cli import common
from vinetrain.core.config import SettingsInput
from vinetrain.synth import SynthConfig, synth


def register(app: typer.Typer) -> None:
    common.command(app, "synth", synth_command)


@common.settings_options(SynthConfig, exclude=("width", "height"), panel="Synth settings")
def synth_command(
    out: Path = typer.Argument(..., help="Output folder (one sub-folder per site)."),
    size: str = typer.Option(None, help="Frame size WIDTHxHEIGHT. (default: 640x480)", show_default=False),
    overwrite: bool = typer.Option(False, help="Replace OUT if it exists and is not empty."),
    settings: SettingsInput = common.SETTINGS,
) -> None:
    """Render synthetic RGB-D drives along vineyard rows, with true masks and rough VIA polygons (settings: e.g.
    --config synth, the bundled configs/synth.yaml)."""
    if size is not None:
        width, height = common.parse_size(size)
        settings = settings.with_overrides(width=width, height=height)
    config = settings.build()
    written = synth(out, config, overwrite=overwrite)
    typer.echo(f"wrote {config.frames * 3} frames for each of {', '.join(config.sites)} to {written}")
