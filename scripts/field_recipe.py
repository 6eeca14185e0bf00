"""The demo's recipe re-tested where it matters, on `field` sites: what each choice buys.

    python scripts/field_recipe.py [--out runs/field-recipe] [--epochs 10] [--frames 40] [--only a,b]
                                   [--clean-model runs/demo/train/run/best.pt]

OUT/base/ holds the demo's stages synth -> annotate -> dataset -> train -> evaluate with `--realism field` and
`--epochs` (reused when unchanged, as in `vinetrain demo`). Each variant then changes one choice of the recipe,
from the same frames, and trains again with everything else as in the base:

    rough          the unrefined VIA polygons as the training masks
    gmm-2          the mixture with the authors' 2 components (ours: 5)
    no-growth      refinement without edge growth (grow_steps 0)
    no-augment     training without augmentation
    paper-net      the paper's network (its x8 mask) instead of paper-fine
    threshold-0.5  the base network scored at 0.5 instead of 0.9 (no training)
    epochs-x2      twice the epochs

`--clean-model` adds a row for a network trained on clean sites (the demo's), scored on the same field test
site. The table (test IoU, pixel accuracy and precision at IoU > 0.4 ... 0.7 on the unseen field site, the
training masks' IoU against the truth, training minutes) is printed and written to OUT/recipe.md and
OUT/recipe.json. Every run trains with the demo's config on one thread (the same speed for each, whatever else
the machine runs) and without its time budget (each its full epochs); a variant takes --epochs x ~35 s on a
quiet core.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from dataclasses import replace
from pathlib import Path

import yaml

from vinetrain.annotations.annotate import annotate_refine
from vinetrain.annotations.settings import AnnotateSettings
from vinetrain.core.config import find_config, load_config
from vinetrain.core.io import atomic_write_text
from vinetrain.core.metrics import mean_mask_iou
from vinetrain.core.progress import console
from vinetrain.core.run import RunOptions
from vinetrain.dataset.build import DatasetSettings, build_dataset
from vinetrain.demo.results import dump
from vinetrain.demo.stages import DemoConfig, run_stages
from vinetrain.evaluate import EvaluateSettings, evaluate
from vinetrain.train.config import TrainConfig
from vinetrain.train.loop import train

LEVELS = ("0.4", "0.5", "0.6", "0.7")
MASK_VARIANTS = {"rough": None, "gmm-2": {"components": 2}, "no-growth": {"grow_steps": 0}}
TRAIN_VARIANTS = {"no-augment": {"augment": False}, "paper-net": {"model": "paper"}}
AGAIN = RunOptions(overwrite=True)  # each variant scores into the same eval folder
VARIANTS = ("base", *MASK_VARIANTS, *TRAIN_VARIANTS, "threshold-0.5", "epochs-x2")


def linked_source(folder: Path, site: Path, masks: Path) -> Path:
    """A build-dataset source: the site's images and manifest with other masks, by relative links."""
    folder.mkdir(parents=True, exist_ok=True)
    for name, target in (("images", site / "images"), ("masks", masks), ("manifest.csv", site / "manifest.csv")):
        link = folder / name
        if not link.is_symlink():
            link.symlink_to(os.path.relpath(target, folder))
    return folder


def masks_of(variant: str, base: Path, config: DemoConfig, out: Path) -> tuple[dict[str, Path], float]:
    """The training masks of each training site for a mask variant, and their mean IoU against the truth."""
    if variant == "base":
        folders = {site: base / "annotate" / "refined" / site for site in config.train_sites}
    elif variant == "rough":
        folders = {site: base / "annotate" / "rough" / site for site in config.train_sites}
    else:
        settings = replace(AnnotateSettings(workers=config.workers), **MASK_VARIANTS[variant])
        folders = {}
        for site in config.train_sites:
            folders[site] = out / "masks" / site
            if not folders[site].is_dir():
                synth_site = base / "synth" / site
                annotate_refine(synth_site / "via.json", synth_site / "images", folders[site], settings)
    scores = [mean_mask_iou(folder, base / "synth" / site / "masks", sorted(p.name for p in folder.glob("*.png")))
              for site, folder in folders.items()]
    return folders, sum(scores) / len(scores)


def dataset_of(folders: dict[str, Path], base: Path, config: DemoConfig, out: Path) -> Path:
    data = out / "dataset"
    if not (data / "manifest.csv").is_file():
        sources = [linked_source(out / "sources" / site, base / "synth" / site, masks)
                   for site, masks in folders.items()]
        build_dataset([*sources, base / "synth" / config.test_site], data,
                      DatasetSettings(test_site=config.test_site, seed=config.seed, workers=config.workers))
    return data


def trained(data: Path, out: Path, train_config: Path, overrides: dict) -> tuple[Path, float]:
    """best.pt of a run (reused when it finished before) and its training minutes."""
    run = out / "run"
    if not (run / "best.pt").is_file() or not (out / "minutes.json").is_file():
        start = time.monotonic()
        train(data, run, load_config(TrainConfig, train_config, overrides), AGAIN)
        (out / "minutes.json").write_text(json.dumps((time.monotonic() - start) / 60))
    return run / "best.pt", json.loads((out / "minutes.json").read_text())


def row(name: str, metrics: dict, mask_iou: float | None, minutes: float | None) -> dict:
    return {"variant": name, "test_iou": metrics["iou"], "pixel_accuracy": metrics["pixel_accuracy"],
            **{f"p>{level}": metrics["precision_at_iou"][level] for level in LEVELS},
            "train_mask_iou": mask_iou, "train_minutes": minutes}


def markdown(rows: list[dict], epochs: int) -> str:
    def cell(value: float | None, digits: int = 3) -> str:
        return "" if value is None else f"{value:.{digits}f}"

    lines = [f"| variant (field sites, {epochs} epochs) | test IoU | pixel acc. | P>0.4 | P>0.5 | P>0.6 | P>0.7 | "
             "train-mask IoU | train min |", "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['variant']} | {cell(r['test_iou'])} | {cell(r['pixel_accuracy'])} | "
                     + " | ".join(cell(r[f"p>{level}"], 2) for level in LEVELS)
                     + f" | {cell(r['train_mask_iou'])} | {cell(r['train_minutes'], 1)} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("runs/field-recipe"))
    parser.add_argument("--epochs", type=int, default=10)
    parser.add_argument("--frames", type=int, default=DemoConfig.frames)
    parser.add_argument("--realism", default="field")
    parser.add_argument("--only", default=",".join(VARIANTS), help=f"Comma-separated: {', '.join(VARIANTS)}.")
    parser.add_argument("--clean-model", type=Path, help="A network trained on clean sites, scored here too.")
    args = parser.parse_args()
    chosen = args.only.split(",")
    unknown = set(chosen) - set(VARIANTS)
    if unknown:
        parser.error(f"unknown variants {', '.join(sorted(unknown))}; choose from {', '.join(VARIANTS)}")

    # The demo's training config, without its time budget and with a fixed thread count: every variant trains
    # its full epochs at the same speed, whatever else the machine runs meanwhile.
    train_config = args.out / "train_recipe.yaml"
    recipe = {**yaml.safe_load(find_config("train_demo").read_text()), "max_minutes": None, "threads": 1}
    atomic_write_text(train_config, yaml.safe_dump(recipe, sort_keys=False))
    config = DemoConfig(realism=args.realism, epochs=args.epochs, frames=args.frames, train_config=str(train_config))
    base = args.out / "base"
    stages = run_stages(base, config, overwrite=False, console=console, last="evaluate")
    _, base_mask_iou = masks_of("base", base, config, args.out)
    minutes = stages.seconds["train"] / 60
    rows = [row("base", dump(stages.results["evaluate"]), base_mask_iou, minutes)] if "base" in chosen else []
    data = base / "dataset" / "data"
    best = base / "train" / "run" / "best.pt"
    for variant in chosen:
        out = args.out / variant
        if variant in MASK_VARIANTS:
            folders, mask_iou = masks_of(variant, base, config, out)
            checkpoint, minutes = trained(dataset_of(folders, base, config, out), out, train_config,
                                          {"epochs": args.epochs})
            metrics = evaluate(checkpoint, out / "dataset", run=AGAIN, out=out / "eval").metrics
            rows.append(row(variant, metrics, mask_iou, minutes))
        elif variant in TRAIN_VARIANTS:
            checkpoint, minutes = trained(data, out, train_config, {"epochs": args.epochs, **TRAIN_VARIANTS[variant]})
            metrics = evaluate(checkpoint, data, run=AGAIN, out=out / "eval").metrics
            rows.append(row(variant, metrics, base_mask_iou, minutes))
        elif variant == "threshold-0.5":
            metrics = evaluate(best, data, EvaluateSettings(threshold=0.5), AGAIN, out=out / "eval").metrics
            rows.append(row(variant, metrics, base_mask_iou, None))
        elif variant == "epochs-x2":
            checkpoint, minutes = trained(data, out, train_config, {"epochs": 2 * args.epochs})
            metrics = evaluate(checkpoint, data, run=AGAIN, out=out / "eval").metrics
            rows.append(row(variant, metrics, base_mask_iou, minutes))
    if args.clean_model is not None:
        metrics = evaluate(args.clean_model, data, run=AGAIN, out=args.out / "clean-model" / "eval").metrics
        rows.append(row(f"trained on clean sites ({args.clean_model})", metrics, None, None))
    table = markdown(rows, args.epochs)
    atomic_write_text(args.out / "recipe.md", table)
    atomic_write_text(args.out / "recipe.json", json.dumps(rows, indent=2) + "\n")
    console.print(table, markup=False)


if __name__ == "__main__":
    main()
