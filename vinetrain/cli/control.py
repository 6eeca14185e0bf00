"""Commands `control` and `control-eval`: the SPC controller on recorded sequences, and the paper's Table II."""

from __future__ import annotations

from pathlib import Path

import typer

from vinetrain.cli import common
from vinetrain.control.settings import ControlSettings, SPCSettings
from vinetrain.core.config import SettingsInput
from vinetrain.core.read_ahead import DEFAULT_READ_AHEAD
from vinetrain.core.run import RunOptions


def register(app: typer.Typer) -> None:
    common.command(app, "control", control_command)
    common.command(app, "control-eval", control_eval_command)


@common.settings_options(ControlSettings, panel="Controller settings")
def control_command(
    out: Path = common.out_option("Commands CSV: frame,abscissa,v_x_raw,w_z_raw,v_x,w_z,fault."),
    model: Path = common.model_option("that segments --rgb"),
    masks: Path = typer.Option(None, "--masks", help="Folder of masks used as the network's thresholded output "
                               "(instead of --model; tests the controller alone)."),
    rgb: Path = typer.Option(None, "--rgb", help="Folder of RGB frames (name order), a video, or a ROS 1/2 or "
                             "RealSense bag (its colour and aligned depth topics)."),
    depth: Path = typer.Option(None, "--depth", help="Folder of aligned depth PNGs (uint16 millimetres), one per "
                               "frame and named as it (frame_0001.jpg: frame_0001.png); without it the depth cut is "
                               "skipped."),
    device: str = common.device_option(),
    json_path: Path = typer.Option(None, "--json", help="Write frames/s and each stage's time and share of the "
                                   "frame time (read, prepare, wait, network, controller, record) as JSON."),
    read_ahead: int = typer.Option(DEFAULT_READ_AHEAD, "--read-ahead", min=0, help="Frames decoded and prepared "
                                   "by a thread ahead of the network, so decoding overlaps inference (0: in the "
                                   "loop, one after the other)."),
    overwrite: bool = common.overwrite_option(),
    settings: SettingsInput = common.SETTINGS,
) -> None:
    """Run the per-frame pipeline (network, threshold, temporal fusion, depth cut, SPC, EMA) over a sequence."""
    from vinetrain.control.run.loop_times import describe
    from vinetrain.control.run.sequence import control

    done = control(out, model, masks, rgb, depth, settings.build(), RunOptions(device, overwrite),
                   json_path=json_path, read_ahead=read_ahead)
    typer.echo(f"wrote {len(done.rows)} commands to {out} ({done.faults} fault frames)")
    typer.echo(describe(done.timing))


@common.settings_options(SPCSettings, panel="Controller settings")
def control_eval_command(
    model: Path = common.model_option("that segments the site's frames"),
    oracle: bool = typer.Option(False, "--oracle", help="Run the controller on the site's true masks (masks/) "
                                "instead of a model: the controller's own Table II."),
    data: Path = typer.Option(..., "--data", help="Site folder: images/, depth/ and manifest.csv with orientation "
                              "and sequence_index (a site of `vinetrain synth`), or a bag of one drive named after "
                              "its orientation (e.g. row3_left.bag)."),
    json_path: Path = typer.Option(None, "--json", help="Write the results as JSON."),
    markdown: Path = typer.Option(None, "--markdown", help="Write our Table II beside the paper's as Markdown."),
    device: str = common.device_option(),
    overwrite: bool = common.overwrite_option(),
    settings: SettingsInput = common.SETTINGS,
) -> None:
    """The paper's Table II: per camera orientation, mean and std of the corridor abscissa, v_x and w_z, and the
    fault rate, beside the paper's figures."""
    from vinetrain.control.run.table2 import control_eval
    from vinetrain.control.run.table2 import markdown as table2_markdown
    from vinetrain.core.errors import VinetrainError
    from vinetrain.core.progress import console

    if (model is None) == (not oracle):
        raise VinetrainError("control-eval: give either --model or --oracle (the site's true masks)")
    results = control_eval(model, data, json_path, settings.build(), RunOptions(device, overwrite),
                           markdown_path=markdown)
    console.print(table2_markdown(results), markup=False)
    if markdown is not None:
        typer.echo(f"wrote {markdown}")
