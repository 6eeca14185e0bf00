"""Time of `SPCController.step` per 224x224 frame, with and without depth: median and p90 in ms.

    .venv/bin/python scripts/bench_control.py            # 2000 frames each
    .venv/bin/python scripts/bench_control.py --frames 10000

The goal is 0.2 ms per frame (numpy on one core); the ratio printed is time / goal, so below 1 meets it. The frame is
a realistic row: two vine bands narrowing towards the vanishing point, a free corridor between them, sky above, a
few stray pixels, and a depth map growing with the row and 0 ("no data") in the sky.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from vinetrain.control import SPCController
from vinetrain.paper import INPUT_SIZE

GOAL_MS = 0.2


def row_frame(size: int = INPUT_SIZE, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A (mask, depth) pair: vine bands on both sides of a corridor, horizon at 40% of the height."""
    rng = np.random.default_rng(seed)
    rows, cols = np.mgrid[0:size, 0:size]
    horizon = 0.4 * size
    # The bands' inner edges converge on the vanishing point, as the rows' perspective does.
    t = np.clip((rows - horizon) / (size - horizon), 0.0, 1.0)
    left_edge = 0.45 * size - 0.30 * size * t
    right_edge = 0.55 * size + 0.30 * size * t
    canopy = (rows > 0.15 * size) & ((cols < left_edge) | (cols > right_edge))
    # Stray false positives in the sky: rows the noise rule has to drop, or the corridor would close.
    stray = (rows < 0.15 * size) & (rng.random((size, size)) < 0.002)
    mask = canopy | stray
    depth = np.where(rows > horizon, 0.5 + 9.5 * (1 - t) ** 2, 0.0).astype(np.float32)
    return mask, depth


def time_steps(controller: SPCController, masks: list[np.ndarray], depth: np.ndarray | None, n: int) -> np.ndarray:
    times = np.empty(n)
    for i in range(n):
        mask = masks[i % len(masks)]
        start = time.perf_counter()
        controller.step(mask, depth)
        times[i] = time.perf_counter() - start
    return times * 1e3


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=2000, help="steps timed per case")
    parser.add_argument("--size", type=int, default=INPUT_SIZE, help="frame width and height")
    args = parser.parse_args()
    # A few different masks so the fusion window really changes from frame to frame.
    frames = [row_frame(args.size, seed) for seed in range(8)]
    masks = [m for m, _ in frames]
    depth = frames[0][1]
    print(f"SPCController.step on {args.size}x{args.size}, {args.frames} frames per case, goal {GOAL_MS} ms")
    for name, d in (("mask only", None), ("mask + depth", depth)):
        controller = SPCController()
        time_steps(controller, masks, d, min(200, args.frames))  # warm-up: allocation of the window, caches
        controller.reset()
        ms = time_steps(controller, masks, d, args.frames)
        median, p90 = np.median(ms), np.percentile(ms, 90)
        print(
            f"  {name:13s} median {median:.4f} ms  p90 {p90:.4f} ms  median/goal {median / GOAL_MS:.2f}  "
            f"faults {controller.faults}/{controller.frames}  last abscissa {controller.previous_abscissa}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
