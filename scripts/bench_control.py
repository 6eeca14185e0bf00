"""The controller alone, then the whole per-frame loop of the robot: median times in ms and frames/s.

    .venv/bin/python scripts/bench_control.py                      # 2000 frames each; the untrained paper network
    .venv/bin/python scripts/bench_control.py --frames 500 --threads 2 --model runs/x/model.onnx

Part 1, `SPCController.step` per 224x224 frame, with and without depth: median and p90 in ms. The goal is 0.2 ms
per frame (numpy on one core); the ratio printed is time / goal, so below 1 meets it. The frame is a realistic row:
two vine bands narrowing towards the vanishing point, a free corridor between them, sky above, a few stray pixels,
and a depth map growing with the row and 0 ("no data") in the sky.

Part 2, the loop of `vinetrain control` on 640x480 RGB-D frames of `vinetrain synth`: read the JPEG and the depth
PNG, preprocess (area resize to the network's input, depth resized nearest), the network in ONNX Runtime on the
CPU with its threshold, then SPC. Goal: 150 frames/s on 2 cores; the paper, on the robot's Core i3: network
22 FPS, controller 5 Hz. Without --model the untrained paper network is exported to a temporary ONNX file: its
weights do not change its time, but its masks mean nothing (empty at the paper's 0.9 threshold), so the
controller's share there is that of such masks (part 1 times it on real rows). The same dozen files are read
again and again, so reading is from the page cache, as a camera's frames come from memory.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from vinetrain.control import SPCController
from vinetrain.control.pipeline import FramePipeline, resize_nearest
from vinetrain.control.spc import Command
from vinetrain.core.io import read_depth, read_rgb
from vinetrain.core.paper import INPUT_SIZE
from vinetrain.runtime.preprocess import to_network_input

GOAL_MS = 0.2
LOOP_GOAL_FPS = 150.0  # on 2 cores
PAPER_NETWORK_FPS, PAPER_CONTROLLER_HZ = 22.0, 5.0  # on the robot's Intel Core i3-4330TE
FRAME_SIZE = (640, 480)  # the RealSense colour stream's width x height
PARTS = ("read", "preprocess", "network", "spc")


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


def synthetic_frames(folder: Path, frames_per_drive: int = 4) -> list[tuple[Path, Path]]:
    """(RGB JPEG, depth PNG) pairs of `vinetrain synth` at 640x480, one site, three camera orientations."""
    from vinetrain.synth import SynthConfig, synth

    width, height = FRAME_SIZE
    synth(folder, SynthConfig(sites=["baone"], frames=frames_per_drive, width=width, height=height))
    site = folder / "baone"
    images = sorted((site / "images").glob("*.jpg"))
    return [(image, site / "depth" / f"{image.stem}.png") for image in images]


def untrained_onnx(folder: Path) -> Path:
    """The paper network, untrained, as `vinetrain export` writes it at 224x224 (FP32, basic optimisations)."""
    import onnx

    from vinetrain.export import graph
    from vinetrain.model.registry import build_model

    path = folder / "paper-untrained.onnx"
    onnx.save(graph.optimize(graph.to_onnx(build_model("paper"), (INPUT_SIZE, INPUT_SIZE), 17, False)), str(path))
    return path


def load_predictor(path: Path, threads: int | None):  # noqa: ANN201 (a vinetrain.runtime.Predictor)
    from vinetrain.runtime.predictor import OnnxPredictor

    return OnnxPredictor(path, "cpu", threads=threads)  # threads None: ONNX Runtime's default, one per core


def loop_frame(predictor, controller: SPCController, rgb_path: Path, depth_path: Path) -> tuple[list[float], Command]:  # noqa: ANN001
    """One frame through the pipeline of `vinetrain control`, split into its parts: (ms per part, command).

    The calls of FramePipeline.step, made one by one so that each can be timed.
    """
    size = tuple(predictor.input_size)
    t0 = time.perf_counter()
    rgb, depth = read_rgb(rgb_path), read_depth(depth_path)
    t1 = time.perf_counter()
    batch, small_depth = to_network_input(rgb, size), resize_nearest(depth, size)
    t2 = time.perf_counter()
    mask = predictor.predict(batch)[0, 0] > predictor.threshold
    t3 = time.perf_counter()
    command = controller.step(mask, small_depth)
    t4 = time.perf_counter()
    return [1e3 * (b - a) for a, b in ((t0, t1), (t1, t2), (t2, t3), (t3, t4))], command


def check_split(predictor, pairs: list[tuple[Path, Path]]) -> None:  # noqa: ANN001
    """The split loop computes what FramePipeline.step computes, so its times are those of `vinetrain control`."""
    pipeline, controller = FramePipeline(predictor), SPCController()
    for rgb_path, depth_path in pairs[:3]:
        expected, _ = pipeline.step(read_rgb(rgb_path), read_depth(depth_path))
        _, got = loop_frame(predictor, controller, rgb_path, depth_path)
        if got != expected:
            raise SystemExit(f"the split loop gives {got}, FramePipeline.step {expected}: its times would not be "
                             "those of the pipeline")


def time_loop(predictor, pairs: list[tuple[Path, Path]], frames: int, warmup: int = 10) -> tuple[np.ndarray, int]:  # noqa: ANN001
    """ms per part (frames x 4) over `frames` frames cycling through `pairs`, after `warmup` untimed ones; faults."""
    controller = SPCController()
    for i in range(warmup):  # ONNX Runtime's first runs allocate its buffers
        loop_frame(predictor, controller, *pairs[i % len(pairs)])
    controller.reset()
    times, faults = np.empty((frames, len(PARTS))), 0
    for i in range(frames):
        times[i], command = loop_frame(predictor, controller, *pairs[i % len(pairs)])
        faults += command.fault
    return times, faults


def cores() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def report_loop(name: str, threads: int | None, times: np.ndarray, faults: int) -> None:
    total = times.sum(axis=1)
    fps = 1e3 / np.median(total)
    width, height = FRAME_SIZE
    print(f"\nPer-frame loop on {width}x{height} RGB-D, {name}, ONNX Runtime CPU threads "
          f"{threads if threads is not None else 'default'}, {cores()} cores, {len(times)} frames (median)")
    for part, column in zip(PARTS, times.T, strict=True):
        median = np.median(column)
        print(f"  {part:10s} {median:8.3f} ms  p90 {np.percentile(column, 90):8.3f} ms  {1e3 / median:9.1f} /s")
    print(f"  {'loop':10s} {np.median(total):8.3f} ms  p90 {np.percentile(total, 90):8.3f} ms  {fps:9.1f} frames/s  "
          f"goal {LOOP_GOAL_FPS:.0f}: {'met' if fps >= LOOP_GOAL_FPS else 'NOT met'} ({fps / LOOP_GOAL_FPS:.2f}x)")
    network_fps = 1e3 / np.median(times[:, PARTS.index("network")])
    spc_hz = 1e3 / np.median(times[:, PARTS.index("spc")])
    print(f"  paper, Core i3: network {PAPER_NETWORK_FPS:.0f} FPS, controller {PAPER_CONTROLLER_HZ:.0f} Hz; here "
          f"network {network_fps:.0f} FPS ({network_fps / PAPER_NETWORK_FPS:.1f}x), controller {spc_hz:.0f} Hz, "
          f"faults {faults}/{len(times)}")


def bench_loop(model: Path | None, threads: int | None, frames: int) -> None:
    with tempfile.TemporaryDirectory(prefix="vinetrain-bench-control-") as tmp:
        folder = Path(tmp)
        pairs = synthetic_frames(folder / "synth")
        path = model if model is not None else untrained_onnx(folder)
        predictor = load_predictor(path, threads)
        check_split(predictor, pairs)
        times, faults = time_loop(predictor, pairs, frames)
        report_loop(path.name if model is not None else "untrained paper network", threads, times, faults)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=2000, help="frames timed per case (controller) and in the loop")
    parser.add_argument("--size", type=int, default=INPUT_SIZE, help="controller frame width and height (part 1)")
    parser.add_argument("--model", type=Path, default=None, help="ONNX file of the network (default: the untrained "
                        "paper network, exported to a temporary file)")
    parser.add_argument("--threads", type=int, default=None, help="ONNX Runtime intra-op threads (default: one per "
                        "core)")
    args = parser.parse_args()
    if args.frames < 1 or (args.threads is not None and args.threads < 1):
        parser.error("--frames and --threads must be at least 1")
    if args.model is not None and not args.model.is_file():
        parser.error(f"--model {args.model}: file not found")
    bench_spc(args.frames, args.size)
    bench_loop(args.model, args.threads, args.frames)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
