"""The closed loop per row layout x controller x world, with a trained network and with true masks: docs/controller.md's
table of `vinetrain simulate` over every combination (vinetrain.sim.matrix, as the demo's report has it).

    python scripts/layout_loop.py [--model runs/demo-field/export/fp32.onnx] [--trials 3] [--seeds 1]
                                  [--realism field] [--row-length 20] [--masks network,true] [--out runs/layout-loop]

Each combination drives `--trials` rows on each of `--seeds` seeds of the unseen `baone` (`vinetrain simulate
--layout L --controller C --world W`). Writes OUT/matrix.json (one row per combination and masks) and
OUT/matrix.md, and prints the table.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from vinetrain.core.io import atomic_write_text, write_json
from vinetrain.core.progress import console
from vinetrain.runtime.predictor import ModelSpec
from vinetrain.sim.loop import SimConfig
from vinetrain.sim.matrix import MASKS, closed_loop_matrix, markdown


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--model", type=Path, default=Path("runs/demo-field/export/fp32.onnx"))
    parser.add_argument("--trials", type=int, default=3)
    parser.add_argument("--seeds", type=int, default=1)
    parser.add_argument("--realism", default="field", choices=("clean", "field"))
    parser.add_argument("--row-length", type=float, default=20.0)
    parser.add_argument("--masks", default="network,true", help="network, true or both (comma-separated)")
    parser.add_argument("--out", type=Path, default=Path("runs/layout-loop"))
    parser.add_argument("--workers", type=int, default=0, help="processes (0: every core)")
    args = parser.parse_args()
    masks = args.masks.split(",")
    if not set(masks) <= set(MASKS) or not masks:
        parser.error(f"--masks: network, true or both, got {args.masks!r}")
    if "network" in masks and not args.model.is_file():
        parser.error(f"--model {args.model}: file not found (run `make demo` first)")
    base = SimConfig(trials=args.trials, seeds=args.seeds, realism=args.realism, row_length=args.row_length)
    model = ModelSpec(args.model, "cpu") if "network" in masks else None

    def done(row: dict) -> None:
        console.print(f"{row['layout']:8s} {row['controller']:8s} {row['world']:8s} {row['masks']:8s} "
                      f"MAE {row['mae_m']:.3f} m, {row['completed']}/{row['trials']}, "
                      f"faults {100 * row['fault_rate']:.1f}%")

    rows = closed_loop_matrix(model, base, masks=masks, workers=args.workers, done=done)
    write_json(args.out / "matrix.json", {"model": str(args.model), "settings": vars(args) | {
        "model": str(args.model), "out": str(args.out)}, "rows": rows})
    table = markdown(rows)
    atomic_write_text(args.out / "matrix.md", table)
    console.print(table, markup=False)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
