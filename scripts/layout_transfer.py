"""Networks on the row layouts they were or were not trained on: vsp, pergola, orchard.

    python scripts/layout_transfer.py [--out runs/layouts] [--models runs/demo-field/train/run/best.pt,...]
                                      [--train-all] [--epochs 6] [--frames 40] [--realism field]

For each layout, the unseen site `baone` is rendered (`vinetrain synth --layout L`, --frames per orientation)
and held out as the test split of a data set (build-dataset needs a training site beside it: `grugliasco` of
the same layout, with its refined rough polygons as a user would have them). Every `--models` network is scored
on each layout's test site. `--train-all` also trains the demo's recipe (configs/train_demo.yaml, --epochs, one
thread) on `grugliasco` of all three layouts together and scores it the same way. The table (test IoU / pixel
accuracy at each network's threshold) is printed and written to OUT/layouts.md.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import yaml

from vinetrain.annotations.annotate import annotate_refine
from vinetrain.annotations.settings import AnnotateSettings
from vinetrain.core.config import find_config, load_config
from vinetrain.core.io import atomic_write_text
from vinetrain.core.progress import console
from vinetrain.core.run import RunOptions
from vinetrain.dataset.build import DatasetSettings, build_dataset
from vinetrain.evaluate import EvaluateSettings, evaluate
from vinetrain.synth import SynthConfig, synth
from vinetrain.train.config import TrainConfig
from vinetrain.train.loop import train

LAYOUTS = ("vsp", "pergola", "orchard")
TRAIN_SITE, TEST_SITE = "grugliasco", "baone"


def site_source(root: Path, layout: str, args: argparse.Namespace) -> tuple[Path, Path]:
    """(training source with refined masks, test site with true masks) of one layout, made once."""
    world = root / "synth" / layout
    if not (world / TEST_SITE / "manifest.csv").is_file():
        synth(world, SynthConfig(sites=[TRAIN_SITE, TEST_SITE], frames=args.frames, realism=args.realism,
                                 layout=layout), RunOptions(overwrite=True))
    refined = root / "refined" / layout
    if not refined.is_dir():
        annotate_refine(world / TRAIN_SITE / "via.json", world / TRAIN_SITE / "images", refined,
                        AnnotateSettings(workers=2))
    source = root / "sources" / f"{TRAIN_SITE}-{layout}"  # a site name per layout: the data set of all three
    if not (source / "manifest.csv").is_symlink():
        source.mkdir(parents=True, exist_ok=True)
        for name, target in (("images", world / TRAIN_SITE / "images"), ("masks", refined),
                             ("manifest.csv", world / TRAIN_SITE / "manifest.csv")):
            (source / name).symlink_to(os.path.relpath(target, source))
    return source, world / TEST_SITE


def dataset(root: Path, name: str, sources: list[Path], test: Path) -> Path:
    data = root / "data" / name
    if not (data / "manifest.csv").is_file():
        build_dataset([*sources, test], data, DatasetSettings(test_site=TEST_SITE, workers=2),
                      RunOptions(overwrite=True))
    return data


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("runs/layouts"))
    parser.add_argument("--models", default="", help="Comma-separated checkpoints or ONNX files to score.")
    parser.add_argument("--train-all", action="store_true")
    parser.add_argument("--epochs", type=int, default=6)
    parser.add_argument("--frames", type=int, default=40)
    parser.add_argument("--realism", default="field")
    args = parser.parse_args()
    sites = {layout: site_source(args.out, layout, args) for layout in LAYOUTS}
    tests = {layout: dataset(args.out, layout, [source], test) for layout, (source, test) in sites.items()}
    models = {Path(m).parent.parent.parent.name or m: Path(m) for m in args.models.split(",") if m}
    if args.train_all:
        run = args.out / "train-all" / "run"
        if not (run / "best.pt").is_file():
            config = args.out / "train_all.yaml"
            recipe = {**yaml.safe_load(find_config("train_demo").read_text()), "max_minutes": None, "threads": 1}
            atomic_write_text(config, yaml.safe_dump(recipe, sort_keys=False))
            data = dataset(args.out, "all", [source for source, _ in sites.values()], sites["vsp"][1])
            train(data, run, load_config(TrainConfig, config, {"epochs": args.epochs}), RunOptions(overwrite=True))
        models["trained on all three layouts"] = run / "best.pt"
    lines = ["| network \\ test site | " + " | ".join(f"{layout} `{TEST_SITE}`" for layout in LAYOUTS) + " |",
             "|---|" + "---|" * len(LAYOUTS)]
    for name, model in models.items():
        cells = []
        for layout in LAYOUTS:
            metrics = evaluate(model, tests[layout], EvaluateSettings(overlays=1), RunOptions(overwrite=True),
                               out=args.out / "eval" / name.replace(" ", "-") / layout).metrics
            cells.append(f"{metrics['iou']:.3f} / {metrics['pixel_accuracy']:.1%}")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    table = "\n".join(lines) + "\n"
    atomic_write_text(args.out / "layouts.md", table)
    console.print(table, markup=False)


if __name__ == "__main__":
    main()
