"""The pixel accuracy a network's output resolution allows: the ceiling of an x8 (the paper's head) or x4 mask.

    python scripts/mask_resolution.py DS [DS ...] [--split test] [--factors 8,4] [--images 60] [--steps 400]

The paper's head sums its logits at 1/8 of the input and upsamples them bilinearly x8, so its mask is a
thresholded bilinear surface over 8-pixel cells. For each data set (a `vinetrain build-dataset` folder), this fits
such a surface to every true mask directly: logits at 1/f, one free value per cell, optimised (Adam, BCE through
the same upsampling the network uses) to reproduce the mask, then thresholded. No network can beat the fitted
logits' pixel accuracy with that head, whatever it learns; the gap to 100% is the leaf gaps and edges finer than
the cells. The first column is the plain alternative: the mask's cell coverage, upsampled and thresholded at 0.5.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch
import torch.nn.functional as F
from rich.table import Table

from vinetrain.core.parallel import free_cores
from vinetrain.core.progress import console
from vinetrain.dataset.segmentation import SegmentationDataset
from vinetrain.model.upsample import Bilinear


def fitted_logit_accuracy(masks: torch.Tensor, factor: int, steps: int) -> float:
    """Pixel accuracy of logits at 1/factor fitted to `masks` (N x 1 x H x W in {0, 1}), upsampled like the head."""
    upsample, size = Bilinear(), masks.shape[-2:]
    # Start from the cell coverage as a logit; the scale 3 inside the loss sharpens the fitted surface's edges.
    logits = (F.avg_pool2d(masks, factor) * 8 - 4).requires_grad_(True)
    optimiser = torch.optim.Adam([logits], lr=0.1)
    for _ in range(steps):
        loss = F.binary_cross_entropy_with_logits(3 * upsample(logits, size), masks)
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
    with torch.no_grad():
        return float(((upsample(logits, size) > 0) == (masks > 0.5)).float().mean())


def coverage_accuracy(masks: torch.Tensor, factor: int) -> float:
    upsampled = Bilinear()(F.avg_pool2d(masks, factor), masks.shape[-2:])
    return float(((upsampled > 0.5) == (masks > 0.5)).float().mean())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("datasets", nargs="+", type=Path)
    parser.add_argument("--split", default="test")
    parser.add_argument("--factors", default="8,4")
    parser.add_argument("--images", type=int, default=60, help="masks per data set, evenly spread")
    parser.add_argument("--steps", type=int, default=400)
    args = parser.parse_args()
    torch.set_num_threads(free_cores())
    factors = [int(f) for f in args.factors.split(",")]
    table = Table(title=f"pixel-accuracy ceiling of a mask upsampled xF ({args.split} split, fitted logits)")
    table.add_column("data set")
    table.add_column("canopy share", justify="right")
    table.add_column(f"coverage x{factors[0]}", justify="right")
    for factor in factors:
        table.add_column(f"x{factor}", justify="right")
    for folder in args.datasets:
        dataset = SegmentationDataset(folder, args.split)
        step = max(1, len(dataset) // args.images)
        masks = torch.stack([dataset[i][1] for i in range(0, len(dataset), step)][: args.images])
        table.add_row(str(folder), f"{masks.mean():.3f}", f"{coverage_accuracy(masks, factors[0]):.1%}",
                      *(f"{fitted_logit_accuracy(masks, factor, args.steps):.1%}" for factor in factors))
    console.print(table)


if __name__ == "__main__":
    main()
