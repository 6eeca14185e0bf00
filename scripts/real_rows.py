"""A pretrained network on real labelled rows: zero real labels, then fine-tuned on a few of them.

    python scripts/real_rows.py --pretrained runs/pretrain/pretrained.pt [--real ../shared/real-frames]
                                [--out runs/real-rows] [--counts 5] [--steps 200] [--lrs 2e-3]

The real-frame variant of the few-shot curve (vinetrain.experiments.real_rows): the network scored on every frame
of --real as it is; then, for each N of --counts, fine-tuned on the N frames spread over the folder's name order
(--steps optimizer steps from the pretrained weights, the few-shot curve's recipe) and scored on the others,
beside the pretrained network on those same frames; each with the corridor abscissa from its masks against the
true masks'. With several --lrs each fine-tune's learning rate is chosen by leave-one-out inside its N frames
(len(lrs) x N fine-tunes more), never on the frames it is scored on. Writes OUT/real_rows.json and
OUT/real_rows.md (the table of docs/real_rows.md).
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from vinetrain.core.errors import VinetrainError
from vinetrain.experiments.few_shot import FewShotSettings, check_steps
from vinetrain.experiments.real_rows import REAL_FRAMES_LR, real_rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--pretrained", type=Path, default=Path("runs/pretrain/pretrained.pt"))
    parser.add_argument("--real", type=Path, default=Path(__file__).resolve().parents[1].parent / "shared" /
                        "real-frames")
    parser.add_argument("--out", type=Path, default=Path("runs/real-rows"))
    parser.add_argument("--counts", type=lambda text: [int(n) for n in text.split(",")], default=[5])
    parser.add_argument("--steps", type=int, default=FewShotSettings.steps)
    parser.add_argument("--lrs", type=lambda text: [float(lr) for lr in text.split(",")],
                        default=[REAL_FRAMES_LR],
                        help="learning rate of the fine-tunes (default: the one chosen inside the choice frames, "
                             "docs/real_rows.md); several (comma-separated): each fine-tune chooses among them by "
                             "leave-one-out inside its own frames")
    args = parser.parse_args()
    try:
        settings = dataclasses.replace(FewShotSettings(), steps=args.steps, threads=0)
        check_steps(settings)
        results = real_rows(args.real, args.out, args.pretrained, args.counts, settings, args.lrs)
    except VinetrainError as exc:
        raise SystemExit(f"error: {exc}") from exc
    print((args.out / "real_rows.md").read_text(), end="")
    print(f"zero real labels: IoU {results['zero_shot']['iou']:.3f} on {results['frames']} frames")


if __name__ == "__main__":
    main()
