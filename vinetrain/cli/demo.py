"""`vinetrain demo`: the whole pipeline on the built-in synthetic vineyard."""

from __future__ import annotations

from pathlib import Path

import typer

from vinetrain.cli import common
from vinetrain.demo import DEFAULT_TRAIN_CONFIG, DemoConfig, demo


def register(app: typer.Typer) -> None:
    app.command("demo")(common.reports_errors(demo_command))


def demo_command(
    out: Path = typer.Option(Path("runs/demo"), help="Folder for every stage's output."),
    train_site: str = typer.Option("grugliasco", help="Synthetic site to annotate, refine and train on."),
    test_site: str = typer.Option("baone", help="Synthetic site held out for testing (with its true masks)."),
    frames: int = typer.Option(40, help="Frames per site and camera orientation."),
    seed: int = typer.Option(0, help="Seed of the synthetic worlds and of the data split."),
    workers: int = typer.Option(2, help="Processes for refinement and data-set building."),
    train_config: Path = typer.Option(DEFAULT_TRAIN_CONFIG, help="Training config (YAML)."),
    overwrite: bool = typer.Option(False, help="Replace the outputs of an earlier demo in OUT."),
) -> None:
    """Synthesise two vineyards, refine rough annotations, build the data set, train, evaluate: then print
    our figures beside the paper's."""
    config = DemoConfig(
        train_site=train_site, test_site=test_site, frames=frames, seed=seed, workers=workers, train_config=train_config
    )
    demo(out, config, overwrite=overwrite)
