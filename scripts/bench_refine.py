"""Throughput of annotate-refine at 1920x1080: images per second, wall clock, the whole command.

    .venv/bin/python scripts/bench_refine.py --workers 2            # renders 24 synthetic 1080p frames first
    .venv/bin/python scripts/bench_refine.py --site /tmp/synth/grugliasco --workers 2

The issue's target is at least 4 images/s on 2 cores (exit status 1 below it). The time includes starting the
worker processes, reading the JPEGs, rasterising, fitting one mixture per image and writing the masks and the
report, so it is what a user waits for.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

from vinetrain.annotations.annotate import annotate_refine
from vinetrain.annotations.settings import AnnotateSettings
from vinetrain.core.run import RunOptions
from vinetrain.synth import SynthConfig, synth

TARGET = 4.0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--site", type=Path, help="a site folder of `vinetrain synth` (images/, via.json)")
    parser.add_argument("--frames", type=int, default=8, help="frames per orientation to render without --site")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--repeat", type=int, default=2, help="runs; the best is reported")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        site = args.site
        if site is None:
            print(f"rendering {3 * args.frames} frames at 1920x1080 ...", flush=True)
            config = SynthConfig(sites=["grugliasco"], frames=args.frames, seed=0, width=1920, height=1080)
            site = synth(Path(tmp) / "synth", config) / "grugliasco"
        rates = []
        for _ in range(args.repeat):
            start = time.perf_counter()
            rows = annotate_refine(site / "via.json", site / "images", Path(tmp) / "masks",
                                   AnnotateSettings(workers=args.workers), RunOptions(overwrite=True))
            rates.append(len(rows) / (time.perf_counter() - start))
        width, height = rows[0]["width"], rows[0]["height"]
    best = max(rates)
    print(f"annotate-refine: {len(rows)} images of {width}x{height}, {args.workers} worker(s): "
          f"{best:.2f} images/s (runs: {', '.join(f'{r:.2f}' for r in rates)}); target >= {TARGET:.0f}: "
          f"{'met' if best >= TARGET else 'NOT met'}")
    return 0 if best >= TARGET else 1


if __name__ == "__main__":
    sys.exit(main())
