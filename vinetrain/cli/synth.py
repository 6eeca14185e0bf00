"""`vinetrain synth`: the built-in synthetic vineyard."""

from __future__ import annotations

from pathlib import Path

import typer

from vinetrain.cli import common
from vinetrain.config import load_config
from vinetrain.synth import SynthConfig, synth


def register(app: typer.Typer) -> None:
    app.command("synth")(common.reports_errors(synth_command))


def synth_command(
    out: Path = typer.Argument(..., help="Output folder (one sub-folder per site)."),
    sites: str = typer.Option(
        None,
        help="Comma-separated site names. 'grugliasco' and 'baone' are presets "
        "modelled on the paper's two vineyards; any other name is a random site drawn "
        "from the name and --seed. (default: grugliasco,baone)",
    ),
    frames: int = typer.Option(
        None, help="Frames per site and camera orientation (centre, left, right). (default: 40)"
    ),
    seed: int = typer.Option(None, help="Seed of the worlds and drives: same seed, same bytes. (default: 0)"),
    size: str = typer.Option(None, help="Frame size WIDTHxHEIGHT. (default: 640x480)"),
    video: bool = typer.Option(None, "--video/--no-video", help="Also write one 30 FPS MP4 per site and orientation."),
    curve_radius: float = typer.Option(None, help="Curved rows of this radius in metres (> 0 bends left, < 0 right)."),
    config: Path = typer.Option(None, help="YAML file of synth settings (see configs/synth.yaml)."),
    overwrite: bool = typer.Option(False, help="Replace OUT if it exists and is not empty."),
) -> None:
    """Render synthetic RGB-D drives along vineyard rows, with true masks and rough VIA polygons."""
    overrides = {
        "sites": common.parse_list(sites) if sites is not None else None,
        "frames": frames,
        "seed": seed,
        "video": video,
        "curve_radius": curve_radius,
    }
    if size is not None:
        overrides["width"], overrides["height"] = common.parse_size(size)
    settings = load_config(SynthConfig, config, overrides)
    written = synth(out, settings, overwrite=overwrite)
    typer.echo(f"wrote {settings.frames * 3} frames for each of {', '.join(settings.sites)} to {written}")
