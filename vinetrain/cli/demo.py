"""`vinetrain demo`: the whole pipeline on the built-in synthetic vineyard."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import typer

from vinetrain.cli import common
from vinetrain.demo import DemoConfig, demo


def register(app: typer.Typer) -> None:
    common.command(app, "demo", demo_command)


@common.config_options(DemoConfig, panel="Demo settings")
def demo_command(
    out: Path = typer.Option(Path("runs/demo"), help="Folder for every stage's output."),
    quick: bool = typer.Option(False, help="Tiny sizes (2 frames per drive at 160x120, 1 epoch): every stage in "
                               "well under 3 minutes; options given here still apply."),
    overwrite: bool = typer.Option(False, help="Replace the outputs of an earlier demo in OUT."),
    overrides: dict[str, Any] | None = None,
) -> None:
    """Synthesise two vineyards, refine rough annotations, build the data set, train, evaluate: then print
    our figures beside the paper's."""
    base = DemoConfig.quick() if quick else DemoConfig()
    demo(out, dataclasses.replace(base, **(overrides or {})), overwrite=overwrite)
