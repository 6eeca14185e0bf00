"""Command `predict`: a network's masks, overlays and corridor on a folder of frames, a video or a bag."""

from __future__ import annotations

from pathlib import Path

import typer

from vinetrain.cli import common
from vinetrain.core.config import SettingsInput
from vinetrain.predict import PredictSettings


def register(app: typer.Typer) -> None:
    common.command(app, "predict", predict_command)


@common.settings_options(PredictSettings, panel="Prediction settings")
def predict_command(
    model: Path = typer.Argument(..., help="Checkpoint (.pt) or ONNX file."),
    source: Path = typer.Argument(..., help="Folder of images (name order), a video, or a ROS 1/2 or RealSense "
                                  "bag (its colour and aligned depth topics)."),
    out: Path = typer.Option(..., "--out", help="Folder for masks/ (0/255 PNG at each frame's size), overlays/ "
                             "and predict.csv (frame, size, canopy share, corridor abscissa, fault)."),
    video: Path = typer.Option(None, "--video", help="Also write the overlays as this MP4 video."),
    device: str = typer.Option("auto", help="auto, cpu, cuda or cuda:N."),
    overwrite: bool = typer.Option(False, help="Replace a non-empty --out folder and an existing --video."),
    settings: SettingsInput = common.SETTINGS,
) -> None:
    """Run the network on real footage and write what it sees: one mask per frame at the frame's own size,
    overlays with the canopy tinted and the controller's corridor drawn, and a CSV of the canopy share and the
    corridor per frame."""
    from vinetrain.predict import predict

    result = predict(model, source, out, settings.build(), video=video, device=device, overwrite=overwrite)
    faults = sum(int(row["fault"]) for row in result.rows)
    typer.echo(f"wrote {len(result.rows)} masks and overlays to {result.out} ({faults} fault frames)"
               + (f"; video {result.video}" if result.video is not None else ""))
