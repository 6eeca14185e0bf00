"""Our exported network beside its peers, in one run, as latency ratios to a plain export in a default session.

    python scripts/bench_peers.py [--checkpoint runs/demo/train/run/best.pt] [--threads 2] [--rounds 5] [--runs 200]

Rows (batch 1, 224x224, CPU):
    plain export, default session   torch.onnx.export of the same network, ONNX Runtime with its defaults
    vinetrain export, GO Y          `vinetrain export` (basic optimisations saved offline), every runtime
                                    optimisation, --threads
    vinetrain export, GO N          the same file with ONNX Runtime's optimisations off
    torchvision LRASPP             torchvision's stock lraspp_mobilenet_v3_large (1 class), same runtime
    PyTorch eager                   the checkpoint in PyTorch, channels-last
    OpenVINO                        our file in OpenVINO (when installed: pip install openvino)
    LiteRT (XNNPACK)                ../shared/peers/paper_fp32.tflite, the paper's own runtime (when
                                    ai-edge-litert is installed and the file exists)

Timings are interleaved over rounds (each round times every row once) and the median per row is reported, so
a busy shared machine disturbs all rows alike.
"""

from __future__ import annotations

import argparse
import tempfile
import warnings
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from vinetrain.export.exporter import ExportSettings, export
from vinetrain.model.checkpoint import load_checkpoint, restore_model
from vinetrain.model.lraspp import LRASPPSegmenter
from vinetrain.model.registry import WithSigmoid
from vinetrain.runtime.sessions import ort_session
from vinetrain.runtime.timing import time_calls

PEERS = Path(__file__).resolve().parent.parent.parent / "shared" / "peers" / "paper_fp32.tflite"


def plain_export(model: torch.nn.Module, path: Path) -> Path:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(WithSigmoid(model).eval(), (torch.rand(1, 3, 224, 224),), str(path), dynamo=False)
    return path


def ort_call(path: Path, threads: int | None, optimize: bool = True) -> Callable[[], object]:
    session = ort_session(path, threads=threads, optimization="all" if optimize else "none")
    feed = {session.get_inputs()[0].name: np.random.default_rng(0).random((1, 3, 224, 224), dtype=np.float32)}
    return lambda: session.run(None, feed)


def torch_call(model: torch.nn.Module, threads: int) -> Callable[[], object]:
    torch.set_num_threads(threads)
    net = WithSigmoid(model).eval().to(memory_format=torch.channels_last)
    frames = torch.rand(1, 3, 224, 224).contiguous(memory_format=torch.channels_last)

    def call() -> object:
        with torch.inference_mode():
            return net(frames)

    return call


def openvino_call(path: Path, threads: int) -> Callable[[], object] | None:
    try:
        import openvino
    except ImportError:
        return None
    compiled = openvino.Core().compile_model(str(path), "CPU", {"PERFORMANCE_HINT": "LATENCY",
                                                                 "INFERENCE_NUM_THREADS": threads})
    request = compiled.create_infer_request()
    frames = np.random.default_rng(0).random((1, 3, 224, 224), dtype=np.float32)
    return lambda: request.infer({0: frames}, share_inputs=True)


def litert_call(threads: int) -> Callable[[], object] | None:
    try:
        from ai_edge_litert.interpreter import Interpreter
    except ImportError:
        return None
    if not PEERS.is_file():
        return None
    interpreter = Interpreter(model_path=str(PEERS), num_threads=threads)
    interpreter.allocate_tensors()
    detail = interpreter.get_input_details()[0]
    interpreter.set_tensor(detail["index"], np.random.default_rng(0).random(detail["shape"], dtype=np.float32))
    return interpreter.invoke


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoint", type=Path, default=Path("runs/demo/train/run/best.pt"))
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--runs", type=int, default=200)
    args = parser.parse_args()

    state = load_checkpoint(args.checkpoint)
    model = restore_model(state, args.checkpoint).eval()
    with tempfile.TemporaryDirectory(prefix="bench-peers-") as tmp:
        folder = Path(tmp)
        ours = export(args.checkpoint, folder / "ours.onnx", settings=ExportSettings(frames=4)).path
        lraspp = plain_export(LRASPPSegmenter(), folder / "lraspp.onnx")
        calls = {
            "plain export, default session": ort_call(plain_export(model, folder / "plain.onnx"), None),
            "vinetrain export, GO Y": ort_call(ours, args.threads),
            "vinetrain export, GO N": ort_call(ours, args.threads, optimize=False),
            "torchvision LRASPP (ORT)": ort_call(lraspp, args.threads),
            "PyTorch eager": torch_call(model, args.threads),
            "OpenVINO": openvino_call(ours, args.threads),
            "LiteRT XNNPACK (paper's runtime)": litert_call(args.threads),
        }
        missing = [name for name, call in calls.items() if call is None]
        calls = {name: call for name, call in calls.items() if call is not None}
        timings: dict[str, list[float]] = defaultdict(list)
        for _ in range(args.rounds):
            for name, call in calls.items():
                timings[name].append(time_calls(call, args.runs, warmup=20).p50_ms)
    base = float(np.median(timings["plain export, default session"]))
    print(f"batch 1, 224x224, {args.threads} threads, median of {args.rounds} rounds of {args.runs} runs (p50)")
    print(f"{'row':36s} {'p50 ms':>7s} {'x plain':>8s}")
    for name in calls:
        ms = float(np.median(timings[name]))
        print(f"{name:36s} {ms:7.3f} {ms / base:8.3f}")
    for name in missing:
        print(f"{name:36s} not run (not installed here)")


if __name__ == "__main__":
    main()
