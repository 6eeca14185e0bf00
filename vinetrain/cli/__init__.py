"""The `vinetrain` command line: a thin Typer layer over importable functions.

Each pipeline stage registers its commands from its own module in this package, so the CLI grows one file
per stage and no command holds logic of its own.
"""

from __future__ import annotations

import typer

from vinetrain import __version__
from vinetrain.cli import common

app = typer.Typer(
    name="vinetrain",
    cls=common.OneLineErrors,
    help="The pipeline of Aghi et al. (2021) for vineyard-row navigation: synthetic RGB-D vineyard, VIA import "
    "and GMM mask refinement, 224x224 data sets, IoU-loss training and evaluation, pruning, ONNX export (FP32, FP16, "
    "INT8), per-device benchmarks (Table I), the SPC controller (Table II), the closed loop and a ROS node. Run "
    "`vinetrain demo` for all of it on the built-in synthetic vineyard.",
    rich_markup_mode="markdown",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"vinetrain {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True, help="Print the version."),
) -> None:
    """vinetrain: the paper's pipeline, from footage to a controller."""


common.register_all(app)


def main() -> None:
    app()
