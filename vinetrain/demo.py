"""`vinetrain demo`: the whole pipeline on the built-in synthetic vineyard, ending with our figures beside the paper's.

OUT/synth/          vinetrain synth (two sites, three camera orientations)
OUT/refined/<site>  vinetrain annotate-refine of the training site's rough VIA polygons
OUT/rough/<site>    the same polygons unrefined (--no-refine), to measure what refinement gains
OUT/sources/<site>  the training site's images with the refined masks (links, no copies)
OUT/dataset/        vinetrain build-dataset, the second site held out for testing (with its true masks)
OUT/train/          vinetrain train with configs/train_demo.yaml
OUT/evaluate/       vinetrain evaluate on the held-out site
OUT/results.json    the figures of the table printed at the end
"""

from __future__ import annotations

import contextlib
import os
import shutil
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from rich.console import Console
from rich.table import Table

from vinetrain import paper
from vinetrain.annotations.annotate import annotate_refine
from vinetrain.config import at_least, find_config, setting
from vinetrain.dataset.build import build_dataset
from vinetrain.errors import VinetrainError
from vinetrain.evaluate import evaluate
from vinetrain.io import is_nonempty_dir, write_json
from vinetrain.metrics import mean_mask_iou
from vinetrain.progress import console as shared_console
from vinetrain.synth import SynthConfig, synth
from vinetrain.train.loop import train

PAPER_FIGURES = {
    "iou": 0.62,
    "pixel_accuracy": 0.927,
    "precision_at_iou": {"0.4": 0.968, "0.5": 0.858, "0.6": 0.628, "0.7": 0.24},
}


@dataclass(frozen=True)
class DemoConfig:
    train_site: str = setting("grugliasco", "Synthetic site to annotate, refine and train on.")
    test_site: str = setting("baone", "Synthetic site held out for testing (with its true masks).")
    frames: int = setting(SynthConfig.frames, "Frames per site and camera orientation.")
    seed: int = setting(SynthConfig.seed, "Seed of the synthetic worlds and of the data split.")
    width: int = setting(SynthConfig.width, "Frame width of the synthetic footage.")
    height: int = setting(SynthConfig.height, "Frame height of the synthetic footage.")
    workers: int = setting(2, "Processes for refinement and data-set building.")
    train_config: str = setting("train_demo", "Training config: a YAML file or a bundled config's name.")
    epochs: int | None = setting(None, "Maximum training epochs (unset: the training config's).")

    def __post_init__(self) -> None:
        if self.train_site == self.test_site:
            raise VinetrainError("demo: the demo trains on one site and tests on another: give two different sites")
        # The sizes and the seed are checked by SynthConfig when the demo builds it.
        at_least("demo", "workers", self.workers, 0)
        if self.epochs is not None:
            at_least("demo", "epochs", self.epochs, 1)

    @classmethod
    def quick(cls, **changes: object) -> DemoConfig:
        """Tiny sizes that still run every stage (a test, or a first look): well under 3 minutes on 2 cores."""
        return cls(**{"frames": 2, "width": 160, "height": 120, "workers": 1, "epochs": 1, **changes})


def demo(
    out: str | Path, config: DemoConfig = DemoConfig(), overwrite: bool = False, console: Console | None = None
) -> dict:
    """Run every stage into `out` (one sub-folder per stage, see the module doc); returns the results."""
    out = Path(out)
    console = console or shared_console
    if is_nonempty_dir(out) and not overwrite:
        raise VinetrainError(f"{out}: folder exists and is not empty (pass --overwrite to replace it)")
    train_config = find_config(config.train_config)
    seconds: dict[str, float] = {}
    site_dir = out / "synth" / config.train_site
    refined, rough = out / "refined" / config.train_site, out / "rough" / config.train_site

    with _stage("synth", seconds, console):
        synth(
            out / "synth",
            SynthConfig(
                sites=[config.train_site, config.test_site],
                frames=config.frames,
                seed=config.seed,
                width=config.width,
                height=config.height,
            ),
            overwrite=overwrite,
        )
    with _stage("annotate-refine", seconds, console):
        report = annotate_refine(
            site_dir / "via.json", site_dir / "images", refined, workers=config.workers, overwrite=overwrite
        )
        # The unrefined polygons too, only to measure what refinement gains against the synthetic truth.
        annotate_refine(site_dir / "via.json", site_dir / "images", rough, refine=False, overwrite=overwrite)
    names = [row["mask"] for row in report]
    rough_iou = mean_mask_iou(rough, site_dir / "masks", names)
    refined_iou = mean_mask_iou(refined, site_dir / "masks", names)
    with _stage("build-dataset", seconds, console):
        source = _link_source(out / "sources" / config.train_site, site_dir, refined)
        build_dataset(
            [source, out / "synth" / config.test_site],
            out / "dataset",
            test_site=config.test_site,
            seed=config.seed,
            workers=config.workers,
            overwrite=overwrite,
        )
    with _stage("train", seconds, console):
        result = train(out / "dataset", out / "train", train_config, {"epochs": config.epochs}, overwrite=overwrite)
    with _stage("evaluate", seconds, console):
        evaluation = evaluate(result.best, out / "dataset", split="test", out=out / "evaluate")

    results = {
        "train_site": config.train_site,
        "test_site": config.test_site,
        "annotation_iou": {"rough": rough_iou, "refined": refined_iou, "images": len(report)},
        "training": {
            "epochs": result.epochs,
            "best_epoch": result.best_epoch,
            "stopped": result.stopped,
            "seconds": seconds["train"],
            "images_per_second": result.images_per_s,
        },
        "test": evaluation.metrics,
        "paper": PAPER_FIGURES,
        "seconds_per_stage": seconds,
    }
    write_json(out / "results.json", results)
    print_results(results, console)
    return results


@contextlib.contextmanager
def _stage(name: str, seconds: dict[str, float], console: Console) -> Iterator[None]:
    console.rule(f"[bold]{name}")
    start = time.perf_counter()
    yield
    seconds[name] = round(time.perf_counter() - start, 1)


def _link_source(source: Path, synth_site: Path, masks: Path) -> Path:
    """A build-dataset source of the synthetic images with the refined masks, by relative links (no copies)."""
    if source.exists():
        shutil.rmtree(source)
    source.mkdir(parents=True)
    for name, target in (
        ("images", synth_site / "images"),
        ("masks", masks),
        ("manifest.csv", synth_site / "manifest.csv"),
    ):
        (source / name).symlink_to(os.path.relpath(target, source))
    return source


def print_results(results: dict, console: Console) -> None:
    test, reference = results["test"], results["paper"]
    table = Table(
        title=f"trained on {results['train_site']}, tested on the unseen {results['test_site']} "
        f"(threshold {paper.SEG_THRESHOLD})"
    )
    table.add_column("metric")
    table.add_column("vinetrain (synthetic)", justify="right")
    table.add_column("paper (real vineyards)", justify="right")
    table.add_row("IoU", f"{test['iou']:.3f}", f"{reference['iou']:.2f}")
    table.add_row("pixel accuracy", f"{test['pixel_accuracy']:.1%}", f"{reference['pixel_accuracy']:.1%}")
    for key, value in reference["precision_at_iou"].items():
        table.add_row(f"precision at IoU > {key}", f"{test['precision_at_iou'][key]:.1%}", f"{value:.1%}")
    quality = results["annotation_iou"]
    table.add_row("annotation IoU, rough -> refined", f"{quality['rough']:.3f} -> {quality['refined']:.3f}", "")
    training = results["training"]
    table.add_row(
        "training", f"{training['seconds'] / 60:.1f} min, {training['images_per_second']:.1f} img/s", "~3 min"
    )
    console.print(table)
