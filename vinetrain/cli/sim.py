"""`vinetrain simulate`: the closed loop on the synthetic vineyard (the paper's Gazebo evaluation)."""

from __future__ import annotations

from pathlib import Path

import typer

from vinetrain.cli import common
from vinetrain.core.config import SettingsInput
from vinetrain.core.run import RunOptions
from vinetrain.sim.loop import SimConfig


def register(app: typer.Typer) -> None:
    common.command(app, "simulate", simulate_command)


@common.settings_options(SimConfig, panel="Simulation settings")
def simulate_command(
    model: Path = common.model_option("that segments the camera frames"),
    oracle: bool = typer.Option(False, help="Use the renderer's true canopy masks instead of a network."),
    json_path: Path = typer.Option(None, "--json", help="Write mae_m, mae_std_m (over seeds), fault_rate, completed, "
                                   "trials and the MAE per seed and per trial as JSON."),
    plot: Path = typer.Option(None, "--plot", help="Write the paths against the midline (PNG; the first seed's)."),
    video: Path = typer.Option(None, "--video", help="Write the controller's frames with their masks (an .mp4 file; "
                               "the first seed's)."),
    overwrite: bool = common.overwrite_option(),
    device: str = common.device_option(),
    settings: SettingsInput = common.SETTINGS,
) -> None:
    """Drive the robot along synthetic rows with the SPC controller in the loop and report the mean absolute
    error of its path to the row midline (the paper, in Gazebo: about 8 cm on straight rows, 19 cm on curved)."""
    from vinetrain.core.errors import VinetrainError
    from vinetrain.sim.run import headline, run_simulation

    if (model is None) == (not oracle):
        raise VinetrainError("simulate: give either --model or --oracle")
    config = settings.build()
    done = run_simulation(model, config, RunOptions(device, overwrite), json_path=json_path, plot=plot, video=video)
    typer.echo(headline(config, done.summary))
    for path in done.written:
        typer.echo(f"wrote {path}")
