"""The controller alone, then the whole per-frame loop of the robot: median times in ms and frames/s.

    .venv/bin/python scripts/bench_control.py                      # 2000 frames each; the untrained paper network
    .venv/bin/python scripts/bench_control.py --frames 500 --model runs/x/model.onnx

Part 1, `SPCController.step` per 224x224 frame, with and without depth: median and p90 in ms. The goal is 0.2 ms
per frame (numpy on one core); the ratio printed is time / goal, so below 1 meets it. The frame is a realistic row:
two vine bands narrowing towards the vanishing point, a free corridor between them, sky above, a few stray pixels,
and a depth map growing with the row and 0 ("no data") in the sky.

Part 2, the loop of `vinetrain control` itself (`vinetrain.control.run.sequence.control`, as `vinetrain control
--json` reports it) on RGB-D recordings of `vinetrain synth` at 224x224 (the network's input: the goal's case)
and 640x480 (the RealSense colour stream): frames/s from the first frame to the last command, and each stage's
time and share (read, prepare, wait, network, controller, record: vinetrain/control/run/loop_times.py), with frames
decoded in the loop and decoded by a thread ahead of the network. Goal: 150 frames/s on 2 cores at 224x224; the
paper, on the robot's Core i3: network 22 FPS, controller 5 Hz. Without --model the untrained paper network is
exported to a temporary ONNX file: its weights do not change its time, but its masks mean nothing, so the
controller's share there is that of such masks (part 1 times it on real rows). Frames come from the page cache,
as a camera's come from memory.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from vinetrain.control import SPCController
from vinetrain.core.paper import INPUT_SIZE
from vinetrain.core.parallel import usable_cores
from vinetrain.core.read_ahead import DEFAULT_READ_AHEAD
from vinetrain.core.run import RunOptions

GOAL_MS = 0.2
LOOP_GOAL_FPS = 150.0  # on 2 cores
PAPER_NETWORK_FPS, PAPER_CONTROLLER_HZ = 22.0, 5.0  # on the robot's Intel Core i3-4330TE
FRAME_SIZE = (640, 480)  # the RealSense colour stream's width x height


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


def bench_spc(frames: int, size: int) -> None:
    # A few different masks so the fusion window really changes from frame to frame.
    pairs = [row_frame(size, seed) for seed in range(8)]
    masks = [m for m, _ in pairs]
    depth = pairs[0][1]
    print(f"SPCController.step on {size}x{size}, {frames} frames per case, goal {GOAL_MS} ms")
    for name, d in (("mask only", None), ("mask + depth", depth)):
        controller = SPCController()
        time_steps(controller, masks, d, min(200, frames))  # warm-up: allocation of the window, caches
        controller.reset()
        ms = time_steps(controller, masks, d, frames)
        median, p90 = np.median(ms), np.percentile(ms, 90)
        print(
            f"  {name:13s} median {median:.4f} ms  p90 {p90:.4f} ms  median/goal {median / GOAL_MS:.2f}  "
            f"faults {controller.faults}/{controller.frames}  last abscissa {controller.previous_abscissa}"
        )


def recording(folder: Path, size: tuple[int, int], frames_per_drive: int) -> Path:
    """A site of `vinetrain synth` (field realism) at `size` (width, height): its images/ and depth/."""
    from vinetrain.synth import SynthConfig, synth

    width, height = size
    synth(folder, SynthConfig(sites=["baone"], frames=frames_per_drive, width=width, height=height,
                              realism="field"))
    return folder / "baone"


def untrained_onnx(folder: Path) -> Path:
    """The paper network, untrained, as `vinetrain export` writes it at 224x224 (FP32, basic optimisations)."""
    import onnx

    from vinetrain.export import graph
    from vinetrain.model.registry import build_model

    path = folder / "paper-untrained.onnx"
    onnx.save(graph.optimize(graph.to_onnx(build_model("paper"), (INPUT_SIZE, INPUT_SIZE), 17, False)), str(path))
    return path


def bench_loop(model: Path | None, frames_per_drive: int) -> None:
    from vinetrain.control.run.loop_times import describe
    from vinetrain.control.run.sequence import control

    with tempfile.TemporaryDirectory(prefix="vinetrain-bench-control-") as tmp:
        folder = Path(tmp)
        path = model if model is not None else untrained_onnx(folder)
        print(f"\nThe loop of `vinetrain control`, {path.name if model else 'untrained paper network'}, ONNX "
              f"Runtime CPU (one thread per core), {usable_cores()} cores, {3 * frames_per_drive} frames")
        for width, height in ((INPUT_SIZE, INPUT_SIZE), FRAME_SIZE):
            site = recording(folder / f"synth-{width}", (width, height), frames_per_drive)
            for ahead in (0, DEFAULT_READ_AHEAD):
                done = control(folder / "commands.csv", model=path, rgb=site / "images", depth=site / "depth",
                               run=RunOptions("cpu", overwrite=True), read_ahead=ahead)
                fps = done.timing["frames_per_second"]
                verdict = (f"goal {LOOP_GOAL_FPS:.0f}: {'met' if fps >= LOOP_GOAL_FPS else 'NOT met'} "
                           f"({fps / LOOP_GOAL_FPS:.2f}x)")
                print(f"  {width}x{height}  {describe(done.timing)}\n      {verdict}")
        print(f"  paper, Core i3: network {PAPER_NETWORK_FPS:.0f} FPS, controller {PAPER_CONTROLLER_HZ:.0f} Hz")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=2000, help="frames timed per case (controller) and in the loop")
    parser.add_argument("--size", type=int, default=INPUT_SIZE, help="controller frame width and height (part 1)")
    parser.add_argument("--model", type=Path, default=None, help="ONNX file of the network (default: the untrained "
                        "paper network, exported to a temporary file)")
    parser.add_argument("--drive-frames", type=int, default=100, help="frames per camera orientation of each "
                        "recording (part 2: three drives)")
    args = parser.parse_args()
    if args.frames < 1 or args.drive_frames < 1:
        parser.error("--frames and --drive-frames must be at least 1")
    if args.model is not None and not args.model.is_file():
        parser.error(f"--model {args.model}: file not found")
    bench_spc(args.frames, args.size)
    bench_loop(args.model, args.drive_frames)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
