"""Which INT8 pays on this CPU: each quantization path's latency as a ratio to FP32 in the same runtime, measured in
the same run, with its parity against PyTorch and its test IoU.

    taskset -c 0 python scripts/bench_int8.py [--checkpoint runs/demo-field/train/run/best.pt]
        [--data runs/demo-field/dataset/data] [--threads 1] [--rounds 7] [--runs 100] [--profile]

Paths: ONNX Runtime's QDQ (the `export --int8` default) per channel and per tensor, with the slow ops (hard-swish's
HardSigmoid and Mul, the head's sigmoid gate and its matrix-product upsampling) kept in float, convolutions
only, and calibrated on 8, 32 or 128 frames; NNCF's post-training quantization (`export --int8 --quantizer nncf`)
on 8, 32 or 128 frames; each file in ONNX Runtime and in OpenVINO, and OpenVINO's FP32 and bf16 with and
without the HSigmoid rewrite (vinetrain.runtime.openvino_model). Timing: interleaved rounds (each round times
every row once; the median over rounds), so a noisy shared machine disturbs every row alike. With --profile,
OpenVINO's per-op times of FP32 and NNCF INT8, with and without the rewrite.
"""

from __future__ import annotations

import argparse
import tempfile
from collections import Counter, defaultdict
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import onnx

from vinetrain.bench.quality import LIMITS_OF, Checks
from vinetrain.export import precision
from vinetrain.export.exporter import ExportSettings, export
from vinetrain.export.metadata import get_metadata, set_metadata
from vinetrain.export.parity import LIMITS
from vinetrain.runtime.openvino_model import compile_openvino
from vinetrain.runtime.predictor import OnnxPredictor
from vinetrain.runtime.timing import time_calls

# ONNX Runtime's quantizable ops in this graph less the slow ones: hard-swish (HardSigmoid, Mul), the sigmoid gate
# and the head's upsampling (MatMul, its inference form)
FAST_OPS = ("Conv", "Add", "Relu", "GlobalAveragePool", "AveragePool")


@dataclass(frozen=True)
class Row:
    name: str
    runtime: str  # whose FP32 the ratio is to
    precision: str  # the parity limits it is held to
    file: Path
    run: Callable[[], object]  # one timed inference
    predict: Callable[[np.ndarray], np.ndarray]


def files(checkpoint: Path, data: Path, folder: Path, calibration: np.ndarray) -> dict[str, Path]:
    made = {"fp32": export(checkpoint, folder / "fp32.onnx", data).path}
    for frames in (8, 32, 128):
        made[f"ort qdq, {frames} frames"] = export(checkpoint, folder / f"ort_{frames}.onnx", data,
                                                   ExportSettings(int8=True, frames=frames)).path
        made[f"nncf, {frames} frames"] = export(checkpoint, folder / f"nncf_{frames}.onnx", data,
                                                ExportSettings(int8=True, quantizer="nncf", frames=frames)).path
    # Variants export does not offer, from the same FP32 graph and the same 32 calibration frames.
    fp32 = onnx.load(str(made["fp32"]))
    for name, options in {"ort qdq per tensor": dict(per_channel=False),
                          "ort qdq, slow ops in float": dict(op_types=FAST_OPS),
                          "ort qdq, convolutions only": dict(op_types=("Conv",))}.items():
        quantized = precision.quantize_int8(onnx.load(str(made["fp32"])), calibration, **options)
        path = folder / f"{name.replace(' ', '_').replace(',', '')}.onnx"
        onnx.save(set_metadata(quantized, {**get_metadata(fp32), "precision": "int8"}), str(path))
        made[name] = path
    return made


def ort_row(name: str, path: Path, threads: int, precision_: str) -> Row:
    predictor = OnnxPredictor(path, "cpu", threads)
    frame = random_frame(predictor.input_size)
    return Row(f"{name}, ONNX Runtime", "onnxruntime", precision_, path, lambda: predictor.predict(frame),
               predictor.predict)


def random_frame(size: tuple[int, int]) -> np.ndarray:
    return np.random.default_rng(0).random((1, 3, *size), dtype=np.float32)


def openvino_row(name: str, path: Path, threads: int, compute: str, precision_: str, size: tuple[int, int],
                 rewrite: bool = True) -> Row:
    compiled = compile_openvino(path, compute, threads, rewrite=rewrite)
    request = compiled.create_infer_request()
    frame = random_frame(size)

    def predict(frames: np.ndarray) -> np.ndarray:
        return np.concatenate([request.infer({0: f[None]})[0].copy() for f in frames])

    label = f"{name}, OpenVINO {compute}{'' if rewrite else ', no HSigmoid rewrite'}"
    return Row(label, "openvino" if rewrite else "openvino, no rewrite", precision_, path,
               lambda: request.infer({0: frame}), predict)


def rows(made: dict[str, Path], threads: int, size: tuple[int, int]) -> list[Row]:
    int8 = [(name, path) for name, path in made.items() if name != "fp32"]
    return [ort_row("FP32", made["fp32"], threads, "fp32"),
            *(ort_row(name, path, threads, "int8") for name, path in int8),
            openvino_row("FP32", made["fp32"], threads, "fp32", "fp32", size),
            openvino_row("FP32", made["fp32"], threads, "bf16", "bf16", size),
            *(openvino_row(name, path, threads, "fp32", "int8", size) for name, path in int8),
            openvino_row("FP32", made["fp32"], threads, "fp32", "fp32", size, rewrite=False),
            openvino_row("nncf, 32 frames", made["nncf, 32 frames"], threads, "fp32", "int8", size, rewrite=False)]


def timed(built: list[Row], rounds: int, runs: int) -> dict[str, float]:
    medians: dict[str, list[float]] = defaultdict(list)
    for _ in range(rounds):
        for row in built:
            medians[row.name].append(time_calls(row.run, runs, warmup=5).p50_ms)
    return {name: float(np.median(values)) for name, values in medians.items()}


def profile(path: Path, threads: int, size: tuple[int, int], rewrite: bool, runs: int = 100) -> Counter:
    """Microseconds per run in each (OpenVINO op type, kernel) pair, from OpenVINO's per-op counters (fp32 float
    ops)."""
    request = compile_openvino(path, "fp32", threads, rewrite=rewrite, profile=True).create_infer_request()
    frame = random_frame(size)
    for _ in range(10):
        request.infer({0: frame})
    spent: Counter = Counter()
    for _ in range(runs):
        request.infer({0: frame})
        for op in request.profiling_info:
            if op.status == op.Status.EXECUTED:
                spent[f"{op.node_type} ({op.exec_type})"] += op.real_time.total_seconds() * 1e6 / runs
    return spent


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoint", type=Path, default=Path("runs/demo-field/train/run/best.pt"))
    parser.add_argument("--data", type=Path, default=Path("runs/demo-field/dataset/data"))
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--runs", type=int, default=100)
    parser.add_argument("--profile", action="store_true")
    args = parser.parse_args()
    checks = Checks(args.data, args.checkpoint)
    with tempfile.TemporaryDirectory(prefix="vinetrain-int8-") as folder:
        made = files(args.checkpoint, args.data, Path(folder), checks.frames)
        metadata = get_metadata(onnx.load(str(made["fp32"])))
        size, threshold = tuple(metadata["input_size"]), metadata["threshold"]
        built = rows(made, args.threads, size)
        latency = timed(built, args.rounds, args.runs)
        fp32 = {row.runtime: latency[row.name] for row in built if row.name.startswith("FP32") and
                row.precision == "fp32"}
        print("| row | p50 ms | x FP32 of its runtime | parity mask IoU (limit) | test IoU | MB |\n" + "|---" * 6 + "|")
        for row in built:
            quality = checks.row(row.predict, size, row.precision, threshold, metadata["source"]["sha256"])
            limit = LIMITS[LIMITS_OF[row.precision]][1]
            print(f"| {row.name} | {latency[row.name]:.2f} | {latency[row.name] / fp32[row.runtime]:.3f} | "
                  f"{quality.parity_mask_iou:.4f} ({limit}){'' if quality.parity_passed else ' FAILED'} | "
                  f"{quality.test_iou:.3f} | {row.file.stat().st_size / 1e6:.2f} |")
        if args.profile:
            for label, path, rewrite in (("FP32", made["fp32"], True), ("NNCF INT8", made["nncf, 32 frames"], True),
                                         ("FP32", made["fp32"], False),
                                         ("NNCF INT8", made["nncf, 32 frames"], False)):
                spent = profile(path, args.threads, size, rewrite)
                print(f"\n{label}, OpenVINO fp32{'' if rewrite else ', no HSigmoid rewrite'}: "
                      f"{sum(spent.values()):.0f} us per run")
                for name, us in spent.most_common(8):
                    print(f"  {name}: {us:.0f} us")


if __name__ == "__main__":
    main()
