"""`vinetrain synth`: the built-in synthetic vineyard."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer

from vinetrain.cli import common
from vinetrain.config import load_config
from vinetrain.synth import SynthConfig, synth


def register(app: typer.Typer) -> None:
    common.command(app, "synth", synth_command)


@common.config_options(SynthConfig, exclude=("width", "height"))
def synth_command(
    out: Path = typer.Argument(..., help="Output folder (one sub-folder per site)."),
    size: str = typer.Option(None, help="Frame size WIDTHxHEIGHT. (default: 640x480)", show_default=False),
    config: Path = typer.Option(None, help="YAML file of synth settings (e.g. configs/synth.yaml); options given "
                                "here override it."),
    overwrite: bool = typer.Option(False, help="Replace OUT if it exists and is not empty."),
    overrides: dict[str, Any] | None = None,
) -> None:
    """Render synthetic RGB-D drives along vineyard rows, with true masks and rough VIA polygons."""
    overrides = dict(overrides or {})
    if size is not None:
        overrides["width"], overrides["height"] = common.parse_size(size)
    settings = load_config(SynthConfig, config, overrides)
    written = synth(out, settings, overwrite=overwrite)
    typer.echo(f"wrote {settings.frames * 3} frames for each of {', '.join(settings.sites)} to {written}")
