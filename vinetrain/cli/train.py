"""Commands `info`, `train` and `evaluate`."""

from __future__ import annotations

from pathlib import Path

import typer

from vinetrain import paper
from vinetrain.cli import common


def register(app: typer.Typer) -> None:
    @app.command()
    @common.reports_errors
    def info(
        model: str = typer.Argument("paper", help="Model name: paper (the paper's head) or lraspp (torchvision's)."),
        size: int = typer.Option(paper.INPUT_SIZE, help="Square input size for the MAC count."),
    ) -> None:
        """Print a model's parameter count, multiply-accumulates per image and the layers its head taps."""
        from vinetrain.model.info import model_info

        result = model_info(model, size)
        typer.echo(f"model       {result.name}")
        typer.echo(f"parameters  {result.parameters:,}")
        typer.echo(f"MACs        {result.macs / 1e6:.1f} M at {size}x{size}")
        typer.echo(f"taps        {', '.join(result.taps)}")

    @app.command()
    @common.reports_errors
    def train(
        data: Path = typer.Option(None, "--data", help="Data set folder (from `vinetrain build-dataset`)."),
        out: Path = typer.Option(None, "--out", help="Run folder for checkpoints, metrics.csv and curves.png."),
        config: Path = typer.Option(None, "--config", help="YAML of training settings, e.g. configs/train_paper.yaml."),
        epochs: int = typer.Option(None, help="Maximum epochs (overrides the config)."),
        batch_size: int = typer.Option(None, help="Global batch size (overrides the config)."),
        lr: float = typer.Option(None, help="Learning rate (overrides the config)."),
        model: str = typer.Option(None, help="paper or lraspp (overrides the config)."),
        pretrained: str = typer.Option(None, help="imagenet, none, or a state-dict file (overrides the config)."),
        freeze_backbone_epochs: int = typer.Option(None, help="Epochs to train the head only before training all "
                                                   "layers (overrides the config)."),
        loss: str = typer.Option(None, help="iou (the paper's soft IoU) or bce_iou (overrides the config)."),
        seed: int = typer.Option(None, help="Random seed (overrides the config)."),
        max_minutes: float = typer.Option(None, help="Wall-clock budget for this invocation (overrides the config)."),
        device: str = typer.Option("auto", help="auto, cpu or cuda."),
        resume: Path = typer.Option(None, "--resume", help="Continue the run in this folder from its last.pt."),
        overwrite: bool = typer.Option(False, help="Replace a non-empty --out folder."),
    ) -> None:
        """Train the segmenter with the paper's soft-IoU loss and early stopping on the validation split.

        Settings not given come from --config, else the paper's (ImageNet weights, 10 epochs, batch 32, RMSprop).

        Under `torchrun --nproc_per_node N -m vinetrain train ...` it trains with DistributedDataParallel.
        """
        from vinetrain.train.loop import train as run_training

        overrides = {"epochs": epochs, "batch_size": batch_size, "lr": lr, "model": model, "pretrained": pretrained,
                     "freeze_backbone_epochs": freeze_backbone_epochs, "loss": loss, "seed": seed,
                     "max_minutes": max_minutes}
        run_training(data, out, config, overrides, device=device, resume=resume, overwrite=overwrite)

    @app.command()
    @common.reports_errors
    def evaluate(
        model: Path = typer.Argument(..., help="Checkpoint (.pt from `vinetrain train`) or ONNX file."),
        data: Path = typer.Option(..., "--data", help="Data set folder."),
        split: str = typer.Option("test", help="train, val or test (test: the held-out site)."),
        threshold: float = typer.Option(paper.SEG_THRESHOLD, help="Threshold on the sigmoid output."),
        json_path: Path = typer.Option(None, "--json", help="Where to write the metrics JSON."),
        out: Path = typer.Option(None, "--out", help="Folder for the overlays (default: next to --json, or "
                                 "MODEL's folder/eval-SPLIT)."),
        device: str = typer.Option("auto", help="auto, cpu or cuda."),
    ) -> None:
        """The paper's metrics on a split: IoU, pixel accuracy, precision at IoU > 0.4...0.7, per site and
        orientation, with overlays of the best and worst frames."""
        from vinetrain.evaluate import evaluate as run_evaluation
        from vinetrain.evaluate import print_report

        print_report(run_evaluation(model, data, split, threshold, json_path, out, device))
