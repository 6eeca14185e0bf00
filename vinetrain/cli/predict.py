"""Command `predict`: a network's masks, overlays and corridor on a folder of frames, a video or a bag."""

from __future__ import annotations

from pathlib import Path

import typer

from vinetrain.cli import common
from vinetrain.core.config import SettingsInput
from vinetrain.core.run import RunOptions
from vinetrain.predict import PredictSettings


def register(app: typer.Typer) -> None:
    common.command(app, "predict", predict_command)


@common.settings_options(PredictSettings, panel="Prediction settings")
def predict_command(
    source: Path = typer.Argument(None, metavar="SOURCE", show_default=False, help="Folder of images (name "
                                  "order), a video, or a ROS 1/2 or RealSense bag (its colour and aligned depth "
                                  "topics)."),
    after_model: Path = common.old_positional(),  # `predict MODEL SOURCE`: SOURCE comes second
    model: Path = common.model_option("to run"),
    out: Path = common.out_option("Folder for masks/ (0/255 PNG at each frame's size), overlays/ and predict.csv "
                                  "(frame, size, canopy share, corridor abscissa, fault)."),
    video: Path = typer.Option(None, "--video", help="Also write the overlays as this MP4 video."),
    device: str = common.device_option(),
    overwrite: bool = common.overwrite_option(),
    settings: SettingsInput = common.SETTINGS,
) -> None:
    """Run the network on real footage and write what it sees: one mask per frame at the frame's own size,
    overlays with the canopy tinted and the controller's corridor drawn, and a CSV of the canopy share and the
    corridor per frame."""
    from vinetrain.predict import predict

    model, source = common.model_then_input(model, source, after_model, "SOURCE")
    result = predict(model, source, out, settings.build(), RunOptions(device, overwrite), video=video)
    faults = sum(int(row["fault"]) for row in result.rows)
    typer.echo(f"wrote {len(result.rows)} masks and overlays to {result.out} ({faults} fault frames)"
               + (f"; video {result.video}" if result.video is not None else ""))
