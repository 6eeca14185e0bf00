"""`vinetrain synth`: the built-in synthetic vineyard."""

from __future__ import annotations

from pathlib import Path

import typer

from vinetrain.cli import common
from vinetrain.core.config import SettingsInput
from vinetrain.core.run import RunOptions
from vinetrain.synth import SynthConfig, synth


def register(app: typer.Typer) -> None:
    common.command(app, "synth", synth_command)


@common.settings_options(SynthConfig, exclude=("width", "height"), panel="Synth settings")
def synth_command(
    out_positional: Path = common.old_positional(),  # `synth OUT`, the spelling before --out
    out: Path = common.out_option("Output folder (one sub-folder per site).", required=False),
    size: str = typer.Option(None, help="Frame size WIDTHxHEIGHT. (default: 640x480)", show_default=False),
    overwrite: bool = common.overwrite_option(),
    settings: SettingsInput = common.SETTINGS,
) -> None:
    """Render synthetic RGB-D drives along vineyard rows, with true masks and rough VIA polygons (settings: e.g.
    --config synth, the bundled configs/synth.yaml)."""
    if size is not None:
        width, height = common.parse_size(size)
        settings = settings.with_overrides(width=width, height=height)
    config = settings.build()
    written = synth(common.given("--out", out, out_positional, "an output folder"), config,
                    RunOptions(overwrite=overwrite))
    typer.echo(f"wrote {config.frames * 3} frames for each of {', '.join(config.sites)} to {written}")
