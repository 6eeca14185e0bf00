"""How few annotated frames a pretrained network needs: the few-shot curve, and pre-annotate's selection vs random.

    python scripts/few_shot.py --pretrained runs/pretrain/pretrained.pt [--out runs/few-shot] [--frames 40]
                               [--steps 200] [--baseline-steps 600] [--draws 3] [--counts 5,10,20,50]
                               [--docs docs]

The unseen site is the preset `baone` (field realism, vsp rows: `vinetrain pretrain` renders only random
`pretrain-NN` sites), --frames per camera orientation at 640x480, as a user's footage. Its rough VIA polygons are
refined by annotate-refine, as a user would have them; the test frames are scored against the TRUE masks. Each
drive (centre, left, right) is split into a fine-tuning pool (its first frames) and a contiguous test block (its
last TEST_BLOCK frames), GAP frames apart, so no test frame is a near-duplicate of a pool frame.

Every fine-tune runs the same number of optimizer steps (--steps, batch 8), not epochs: an epoch is the chosen
frames repeated to EPOCH_IMAGES images (each copy augmented anew), so 5 frames get as much training as 50. The
recipe is configs/train_demo.yaml on one thread, without early stopping (the validation split is a few of the
training frames themselves: a user with 10 frames has no others), scored after the last step (last.pt):

    curve      N in --counts frames spread over the pool (the middle frame of each of N equal runs), from the
               pretrained network (lr PRETRAINED_LR) and from scratch (the recipe's lr)
    baseline   from scratch on every pool frame, --baseline-steps
    selection  N = 10 frames chosen by pre-annotate's rule (vinetrain.preannotate: the pretrained network's least
               sure frame of each of 10 equal runs of the pool) vs --draws sets of 10 random pool frames, each
               fine-tuned from the pretrained network like the curve

ImageNet weights are not measured: none are on disk here and nothing is downloaded. Writes OUT/few_shot.json,
OUT/few_shot.md and OUT/few_shot.png, copied to --docs (unless --docs ''). Finished runs are reused (OUT/results/).
TEST_BLOCK, GAP, EPOCH_IMAGES and PRETRAINED_LR are vinetrain.experiments.few_shot.FewShotSettings' defaults.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from vinetrain.core.errors import VinetrainError
from vinetrain.core.io import atomic_write_bytes
from vinetrain.core.progress import console
from vinetrain.core.run import RunOptions
from vinetrain.experiments.few_shot import FewShotSettings, check_steps, few_shot, tables
from vinetrain.synth import SynthConfig, synth

SITE = "baone"


def counts(text: str) -> list[int]:
    """--counts 5,10,20: argparse names the option and the value when one is not an integer."""
    return [int(n) for n in text.split(",")]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--pretrained", type=Path, default=Path("runs/pretrain/pretrained.pt"))
    parser.add_argument("--out", type=Path, default=Path("runs/few-shot"))
    parser.add_argument("--frames", type=int, default=40, help="Frames per camera orientation of the unseen site.")
    parser.add_argument("--steps", type=int, default=FewShotSettings.steps)
    parser.add_argument("--baseline-steps", type=int, default=FewShotSettings.baseline_steps)
    parser.add_argument("--draws", type=int, default=FewShotSettings.draws)
    parser.add_argument("--counts", type=counts, default=FewShotSettings().counts,
                        help=f"Frame counts of the curve; {FewShotSettings.select} among them.")
    parser.add_argument("--docs", default="docs", help="Where few_shot.json and few_shot.png are copied ('': not).")
    args = parser.parse_args()
    try:
        settings = FewShotSettings(counts=args.counts, steps=args.steps,
                                   baseline_steps=args.baseline_steps, draws=args.draws)
        check_steps(settings)
        world = args.out / "synth"
        if not (world / SITE / "manifest.csv").is_file():
            synth(world, SynthConfig(sites=[SITE], frames=args.frames, realism="field", layout="vsp"),
                  RunOptions(overwrite=True))
        results = few_shot(world / SITE, args.out, args.pretrained, settings)
    except VinetrainError as exc:
        raise SystemExit(f"error: {exc}") from exc
    if args.docs:
        for name in ("few_shot.json", "few_shot.png"):
            atomic_write_bytes(Path(args.docs) / name, (args.out / name).read_bytes())
    console.print(tables(results, settings), markup=False)


if __name__ == "__main__":
    main()
