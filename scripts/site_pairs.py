"""The demo's segmentation figures on several pairs of sites: how far they hold beyond the two presets.

    python scripts/site_pairs.py [--pairs vigna:colle,nord:sud,grugliasco:baone] [--out runs/site-pairs]
                                 [--train-config train_demo] [--frames 40] [--companion-sites 3] [--retrain]

Each pair runs the demo's stages synth -> annotate -> dataset -> train -> evaluate into OUT/TRAIN-TEST/ (stages
whose inputs did not change are reused, as in `vinetrain demo`; `--retrain` redoes training and evaluation, for a
change of code that the stage fingerprints cannot see). Names other than the two presets are random sites drawn
from the name; `a+b:c` trains on the sites a and b (each with --frames frames per orientation). The table at the
end gives test IoU and pixel accuracy at the paper's threshold on the unseen site.
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

from rich.table import Table

from vinetrain.core.progress import console
from vinetrain.demo.stages import DemoConfig, run_stages


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--pairs", default="vigna:colle,nord:sud,grugliasco:baone")
    parser.add_argument("--out", type=Path, default=Path("runs/site-pairs"))
    parser.add_argument("--train-config", default="train_demo")
    parser.add_argument("--frames", type=int, default=DemoConfig.frames)
    parser.add_argument("--companion-sites", type=int, default=DemoConfig.companion_sites)
    parser.add_argument("--retrain", action="store_true")
    args = parser.parse_args()
    table = Table(title=f"unseen-site segmentation, training config {args.train_config}")
    for column in ("train site", "test site", "IoU", "pixel accuracy", "epochs", "train minutes"):
        table.add_column(column, justify="left" if "site" in column else "right")
    for pair in args.pairs.split(","):
        train_site, test_site = pair.split(":")
        out = args.out / f"{train_site}-{test_site}"
        if args.retrain:
            for stage in ("train", "evaluate"):
                shutil.rmtree(out / stage, ignore_errors=True)
        config = DemoConfig(train_site=train_site.split("+"), test_site=test_site,
                            train_config=args.train_config, frames=args.frames,
                            companion_sites=args.companion_sites)
        stages = run_stages(out, config, overwrite=False, console=console, last="evaluate")
        metrics, train = stages.results["evaluate"], stages.results["train"]
        table.add_row(train_site, test_site, f"{metrics.iou:.3f}", f"{metrics.pixel_accuracy:.1%}",
                      str(train.epochs), f"{stages.seconds['train'] / 60:.1f}")
        console.print(table)


if __name__ == "__main__":
    main()
