"""The closed loop for every row layout x controller x world, with a network and with the renderer's true masks.

    rows = closed_loop_matrix(ModelSpec("fp32.onnx", "cpu"), SimConfig(trials=3, seeds=3, realism="field"),
                              workers=2)
    print(markdown(rows))

One row per (layout, controller, world, masks): MAE to the midline (mean +- std over seeds), trials completed and
the fault rate, as `vinetrain simulate` reports each. The demo's report and the table in docs/controller.md come
from here, so the two say the same thing about which controller each layout needs.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace
from itertools import product

from vinetrain.control.spc import CONTROLLERS, Controller
from vinetrain.core.errors import VinetrainError
from vinetrain.runtime.predictor import ModelSpec
from vinetrain.sim.loop import WORLDS, RowShape, SimConfig, simulate_all
from vinetrain.world.overhead import LAYOUTS, Layout

MASKS = ("network", "true")  # what the controller steers on: the network's masks, or the renderer's (oracle)
COLUMNS = ("layout", "controller", "world", "masks", "mae_m", "mae_std_m", "completed", "trials", "fault_rate")


def closed_loop_matrix(model: ModelSpec | None, base: SimConfig = SimConfig(),
                       layouts: Sequence[Layout] = LAYOUTS, controllers: Sequence[Controller] = CONTROLLERS,
                       worlds: Sequence[RowShape] = WORLDS, masks: Sequence[str] = MASKS, workers: int = 1,
                       done: Callable[[dict], None] | None = None) -> list[dict]:
    """`base` at each layout x controller x world, on the network's masks (`model`) and on the true masks, as
    `masks` asks, over `workers` processes (vinetrain.sim.loop.simulate_all); `done` is called with each row."""
    if "network" in masks and model is None:
        raise VinetrainError("the layout table on the network's masks needs a network")
    sources = [(name, model if name == "network" else None) for name in MASKS if name in masks]
    runs = [(layout, controller, world, masks_name, spec, replace(base, layout=layout, controller=controller,
                                                                 world=world))
            for layout, controller, world in product(layouts, controllers, worlds) for masks_name, spec in sources]
    results = simulate_all([(spec, config) for *_, spec, config in runs], workers)
    rows = []
    for (layout, controller, world, masks_name, _, _), result in zip(runs, results, strict=True):
        summary = result.summary()
        row = {"layout": layout, "controller": controller, "world": world, "masks": masks_name,
               **{key: summary[key] for key in COLUMNS[4:]}}
        rows.append(row)
        if done is not None:
            done(row)
    return rows


def markdown(rows: list[dict]) -> str:
    """Layout x controller down, straight and curved across, network and true masks in each cell."""
    def cell(row: dict | None) -> str:
        if row is None:
            return "-"
        spread = f" +- {row['mae_std_m']:.3f}" if row["mae_std_m"] is not None else ""
        return (f"{row['mae_m']:.3f}{spread} m, {row['completed']}/{row['trials']}, "
                f"faults {100 * row['fault_rate']:.1f}%")

    index = {(r["layout"], r["controller"], r["world"], r["masks"]): r for r in rows}
    worlds = [w for w in WORLDS if any(r["world"] == w for r in rows)]
    sources = [m for m in MASKS if any(r["masks"] == m for r in rows)]
    header = ["layout", "controller", *(f"{world}, {masks} masks" for world in worlds for masks in sources)]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    pairs = dict.fromkeys((r["layout"], r["controller"]) for r in rows)
    for layout, controller in pairs:
        cells = [cell(index.get((layout, controller, world, masks))) for world in worlds for masks in sources]
        lines.append(f"| {layout} | {controller} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
