"""Sizes, latency and test IoU of every export of one checkpoint, as ratios to FP32 measured in the same run.

    python scripts/bench_export.py [--checkpoint runs/demo/train/run/best.pt] [--data runs/demo/dataset/data]
                                   [--finetune-epochs 3] [--threads 2] [--rounds 5] [--runs 200]

Exports FP32, FP16 (weights and full modes), INT8 and a structured-pruned network (ratio 0.3, fine-tuned on the
data set, then FP32 and FP16) into a temporary folder, then times them in ONNX Runtime on the CPU in interleaved
rounds (each round times every file once; the median over rounds is reported), so a noisy shared machine
disturbs every variant alike. With --profile, ONNX Runtime's per-op profile of FP32 and INT8 is printed too.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np

from vinetrain.core.run import RunOptions
from vinetrain.evaluate import evaluate
from vinetrain.export.exporter import ExportSettings, export
from vinetrain.prune.pruner import PruneSettings, prune
from vinetrain.runtime.sessions import ort_session
from vinetrain.runtime.timing import ort_latency


def variants(checkpoint: Path, data: Path, folder: Path, finetune_epochs: int) -> dict[str, Path]:
    files = {}
    for name, settings in {
        "fp32": ExportSettings(),
        "fp16 weights": ExportSettings(fp16=True, fp16_mode="weights"),
        "fp16 full": ExportSettings(fp16=True, fp16_mode="full"),
        "int8": ExportSettings(int8=True),
    }.items():
        files[name] = export(checkpoint, folder / f"{name.replace(' ', '_')}.onnx", data, settings).path
    pruned = prune(checkpoint, folder / "pruned.pt", PruneSettings(ratio=0.3, finetune_epochs=finetune_epochs,
                                                                     latency_runs=0), data=data,
                   run=RunOptions("cpu")).path
    files["pruned fp32"] = export(pruned, folder / "pruned_fp32.onnx", data).path
    files["pruned fp16"] = export(pruned, folder / "pruned_fp16.onnx", data,
                                  ExportSettings(fp16=True, fp16_mode="weights")).path
    return files


def op_profile(path: Path, threads: int, runs: int = 100) -> Counter:
    """Microseconds per run spent in each op type, from ONNX Runtime's profiler."""
    # The profile goes beside the model, in the temporary folder.
    session = ort_session(path, threads=threads, profile_prefix=path.with_suffix(""))
    feed = {"images": np.random.default_rng(0).random((1, 3, 224, 224), dtype=np.float32)}
    for _ in range(runs):
        session.run(None, feed)
    events = json.loads(Path(session.end_profiling()).read_text())
    per_op: Counter = Counter()
    for event in events:
        if event.get("cat") == "Node" and event["name"].endswith("_kernel_time"):
            per_op[event["args"]["op_name"]] += event["dur"] / runs
    return per_op


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoint", type=Path, default=Path("runs/demo/train/run/best.pt"))
    parser.add_argument("--data", type=Path, default=Path("runs/demo/dataset/data"))
    parser.add_argument("--finetune-epochs", type=int, default=3)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--runs", type=int, default=200)
    parser.add_argument("--profile", action="store_true")
    args = parser.parse_args()

    with tempfile.TemporaryDirectory(prefix="bench-export-") as tmp:
        folder = Path(tmp)
        files = variants(args.checkpoint, args.data, folder, args.finetune_epochs)
        iou = {name: evaluate(path, args.data, run=RunOptions("cpu"), out=folder / f"eval-{i}").metrics["iou"]
               for i, (name, path) in enumerate(files.items())}
        timings = defaultdict(list)
        for _ in range(args.rounds):
            for name, path in files.items():
                timings[name].append(ort_latency(path, (224, 224), args.threads, runs=args.runs).p50_ms)
        base_ms, base_mb, base_iou = np.median(timings["fp32"]), files["fp32"].stat().st_size / 1e6, iou["fp32"]
        print(f"{args.checkpoint}, ONNX Runtime CPU, batch 1, {args.threads} threads, median of {args.rounds} rounds "
              f"of {args.runs} runs")
        print(f"{'variant':14s} {'MB':>6s} {'x FP32':>7s} {'p50 ms':>7s} {'x FP32':>7s} {'test IoU':>9s} {'dIoU':>7s}")
        for name, path in files.items():
            size, ms = path.stat().st_size / 1e6, float(np.median(timings[name]))
            print(f"{name:14s} {size:6.2f} {size / base_mb:7.3f} {ms:7.3f} {ms / base_ms:7.3f} {iou[name]:9.3f} "
                  f"{iou[name] - base_iou:+7.3f}")
        if args.profile:
            for name in ("fp32", "int8"):
                per_op = op_profile(files[name], args.threads)
                print(f"\nper-op profile, {name}: {sum(per_op.values()):.0f} us per run")
                for op, us in per_op.most_common(10):
                    print(f"  {op:26s} {us:7.0f} us")


if __name__ == "__main__":
    main()
