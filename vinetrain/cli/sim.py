"""`vinetrain simulate`: the closed loop on the synthetic vineyard (the paper's Gazebo evaluation)."""

from __future__ import annotations

from pathlib import Path

import typer

from vinetrain.cli import common
from vinetrain.core.config import SettingsInput
from vinetrain.sim.loop import SimConfig


def register(app: typer.Typer) -> None:
    common.command(app, "simulate", simulate_command)


@common.settings_options(SimConfig, panel="Simulation settings")
def simulate_command(
    model: Path = typer.Option(None, "--model", help="Checkpoint or ONNX file that segments the camera frames."),
    oracle: bool = typer.Option(False, help="Use the renderer's true canopy masks instead of a network."),
    json_path: Path = typer.Option(None, "--json", help="Write mae_m, mae_std_m (over seeds), fault_rate, completed, "
                                   "trials and the MAE per seed and per trial as JSON."),
    plot: Path = typer.Option(None, "--plot", help="Write the paths against the midline (PNG; the first seed's)."),
    video: Path = typer.Option(None, "--video", help="Write the controller's frames with their masks (an .mp4 file; "
                               "the first seed's)."),
    overwrite: bool = typer.Option(False, help="Replace --json, --plot and --video files that exist."),
    device: str = typer.Option("auto", help="auto, cpu, cuda or cuda:N."),
    settings: SettingsInput = common.SETTINGS,
) -> None:
    """Drive the robot along synthetic rows with the SPC controller in the loop and report the mean absolute
    error of its path to the row midline (the paper, in Gazebo: about 8 cm on straight rows, 19 cm on curved)."""
    from vinetrain.core.errors import VinetrainError
    from vinetrain.core.figures import check_figure_path, check_video_path
    from vinetrain.core.io import check_outputs, write_json
    from vinetrain.runtime.predictor import load_model
    from vinetrain.sim.loop import simulate
    from vinetrain.sim.plot import plot_paths, write_video

    if (model is None) == (not oracle):
        raise VinetrainError("simulate: give either --model or --oracle")
    config = settings.build()
    if video is not None:
        check_video_path(video)  # before the drive, not after it
    check_outputs({"--json": json_path, "--plot": plot, "--video": video}, [model], overwrite)
    check_figure_path("--plot", plot)
    frames: list | None = [] if video is not None else None
    predictor = load_model(model, device, config.runtime, config.threads) if model is not None else None
    result = simulate(predictor, config, frames)
    summary = result.summary()
    spread = f" +- {summary['mae_std_m']:.4f} (std over {config.seeds} seeds)" if config.seeds > 1 else ""
    mae = f"MAE {summary['mae_m']:.4f}{spread} m (paper {summary['paper_mae_m']} m)"
    if not summary["completed"]:  # the error of a robot that stopped short is no path's, beside the paper's
        mae = (f"no row completed: the robot drove {summary['driven_m']:.1f} of {config.row_length:g} m on "
               f"average, so there is no MAE to set beside the paper's (its error: {summary['mae_m']:.4f} m)")
    typer.echo(f"{config.world} {config.layout} rows, {config.controller}, {summary['model']}: {mae}, "
               f"{summary['completed']}/{summary['trials']} rows completed, fault rate {summary['fault_rate']:.1%}")
    if json_path is not None:
        typer.echo(f"wrote {write_json(json_path, summary)}")
    if plot is not None:
        typer.echo(f"wrote {plot_paths(result, plot)}")
    if frames:
        typer.echo(f"wrote {write_video(frames, video, config.rate_hz)}")
