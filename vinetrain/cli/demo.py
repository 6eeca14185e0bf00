"""`vinetrain demo`: the whole pipeline on the built-in synthetic vineyard."""

from __future__ import annotations

from pathlib import Path

import typer

from vinetrain.cli import common
from vinetrain.core.config import SettingsInput
from vinetrain.core.run import RunOptions
from vinetrain.demo.stages import DemoConfig, demo


def register(app: typer.Typer) -> None:
    common.command(app, "demo", demo_command)


@common.settings_options(DemoConfig, panel="Demo settings")
def demo_command(
    out: Path = common.out_option("Folder for every stage's output.", required=False, default=Path("runs/demo")),
    quick: bool = typer.Option(False, help="Tiny sizes (2 frames per drive at 160x120, 1 epoch): every stage, in "
                               "a fraction of the full demo's time; options given here still apply."),
    overwrite: bool = common.overwrite_option(),
    settings: SettingsInput = common.SETTINGS,
) -> None:
    """The whole pipeline on the built-in synthetic vineyard: synthesise the training sites and the unseen test
    site, refine rough annotations, build the data set, train, evaluate, prune, export (FP32, FP16, INT8),
    benchmark, run the controller (Table II) and the closed loop, map a vegetation index; then print our figures
    beside the paper's and write OUT/report.html. Stages whose inputs and settings are unchanged are reused."""
    demo(out, settings.build(DemoConfig.quick() if quick else None), RunOptions(overwrite=overwrite))
