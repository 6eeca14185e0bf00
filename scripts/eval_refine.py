"""Mask quality of annotate-refine on the synthetic vineyard: mean IoU against the true masks, per site.

    .venv/bin/vinetrain synth /tmp/synth --sites grugliasco,baone --frames 20 --seed 1   # 60 frames per site
    .venv/bin/python scripts/eval_refine.py /tmp/synth --workers 2

Each site's rough VIA polygons are rasterised as drawn (--no-refine) and refined, both through the
`annotate_refine` function the CLI calls; both are compared with the renderer's true masks. The issue's target:
refinement raises the mean IoU by at least 0.10, to at least 0.85, on every site (exit status 1 otherwise).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from dataclasses import asdict, fields
from pathlib import Path

from vinetrain.annotations.annotate import annotate_refine
from vinetrain.annotations.refine import RefineSettings
from vinetrain.annotations.settings import AnnotateSettings
from vinetrain.core.metrics import mean_mask_iou
from vinetrain.core.run import RunOptions

MIN_GAIN, MIN_IOU = 0.10, 0.85


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("synth", type=Path, help="output folder of `vinetrain synth`")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--shared", action="store_true", help="one mixture per site instead of per image")
    for field in fields(RefineSettings):
        parser.add_argument(f"--{field.name.replace('_', '-')}", type=type(field.default), default=field.default)
    args = parser.parse_args()
    settings = RefineSettings(**{f.name: getattr(args, f.name) for f in fields(RefineSettings)})
    sites = sorted(p.parent for p in args.synth.glob("*/via.json"))
    if not sites:
        parser.error(f"{args.synth}: no <site>/via.json; run `vinetrain synth` first")
    print(f"settings: {settings}, shared={args.shared}")
    print(f"{'site':<14}{'frames':>7}{'rough IoU':>11}{'refined IoU':>13}{'gain':>8}")
    passed = True
    with tempfile.TemporaryDirectory() as tmp:
        for site in sites:
            common = {"labels": ["type=vine"], "workers": args.workers}
            again = RunOptions(overwrite=True)
            rough_dir, refined_dir = Path(tmp) / site.name / "rough", Path(tmp) / site.name / "refined"
            rows = annotate_refine(site / "via.json", site / "images", rough_dir,
                                   AnnotateSettings(refine=False, **common), again)
            start = time.perf_counter()
            annotate_refine(site / "via.json", site / "images", refined_dir,
                            AnnotateSettings(**asdict(settings), shared=args.shared, **common), again)
            seconds = time.perf_counter() - start
            names = [r["mask"] for r in rows]
            rough = mean_mask_iou(rough_dir, site / "masks", names)
            refined = mean_mask_iou(refined_dir, site / "masks", names)
            ok = refined - rough >= MIN_GAIN and refined >= MIN_IOU
            passed &= ok
            print(f"{site.name:<14}{len(rows):>7}{rough:>11.3f}{refined:>13.3f}{refined - rough:>+8.3f}  "
                  f"{'ok' if ok else 'BELOW TARGET'}  ({len(rows) / seconds:.1f} images/s)")
    print(f"target: gain >= {MIN_GAIN:.2f} and refined IoU >= {MIN_IOU:.2f} on every site: "
          f"{'met' if passed else 'NOT met'}")
    return 0 if passed else 1


if __name__ == "__main__":
    sys.exit(main())
