"""Training throughput with 1 and 2 PyTorch threads, on a quiet machine and with one core taken, in one run.

    python scripts/bench_train_threads.py [--data runs/demo/dataset/data] [--epochs 2]

"busy" starts a process that spins on one core for the whole measurement, as another job on a shared 2-core
machine would. `threads 0` is vinetrain's policy: the cores other processes leave idle when training starts.
"""

from __future__ import annotations

import argparse
import multiprocessing
import tempfile
import time
from pathlib import Path

from vinetrain.core.config import load_config
from vinetrain.core.run import RunOptions
from vinetrain.train.config import TrainConfig
from vinetrain.train.loop import train


def spin(stop_at: float) -> None:
    while time.time() < stop_at:
        pass


def images_per_second(data: Path, threads: int, epochs: int) -> float:
    with tempfile.TemporaryDirectory(prefix="threads-") as folder:
        changes = {"epochs": epochs, "threads": threads, "max_minutes": None, "patience": epochs + 1}
        result = train(data, Path(folder) / "run", load_config(TrainConfig, "train_demo", changes), RunOptions("cpu"))
    return result.images_per_s


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", type=Path, default=Path("runs/demo/dataset/data"))
    parser.add_argument("--epochs", type=int, default=2)
    args = parser.parse_args()
    results = {}
    for load in ("quiet", "busy"):
        burner = None
        if load == "busy":
            burner = multiprocessing.get_context("spawn").Process(target=spin, args=(time.time() + 600,))
            burner.start()
            time.sleep(2)
        try:
            for threads in (1, 2, 0):
                results[load, threads] = images_per_second(args.data, threads, args.epochs)
        finally:
            if burner is not None:
                burner.terminate()
    print(f"{'machine':8s} {'1 thread':>9s} {'2 threads':>10s} {'threads 0 (free cores)':>23s}   images/s")
    for load in ("quiet", "busy"):
        print(f"{load:8s} {results[load, 1]:9.1f} {results[load, 2]:10.1f} {results[load, 0]:23.1f}")


if __name__ == "__main__":
    main()
