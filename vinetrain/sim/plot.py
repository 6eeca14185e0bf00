"""The trajectories against the midline, like the paper's Fig. 4 and 5: a top view and the lateral error."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vinetrain.core import figures
from vinetrain.core.overlay import paint
from vinetrain.sim.loop import SimResult, clearance


def plot_paths(result: SimResult, path: str | Path) -> Path:
    """The first seed's trials (each seed has its own world); the MAE of every seed in the title."""
    plt = figures.pyplot()
    run = result.runs[0]
    layout = run.world.layout
    figure, (top, error) = plt.subplots(2, 1, figsize=(9, 6.5))
    every_a = np.linspace(0, max(max(layout.to_rows(*np.asarray(t.path).T)[0]) for t in run.trials if t.path)
                          + 2, 200)
    for offset in layout.row_offsets:
        if abs(offset - run.midline) < layout.spacing * 1.5:
            top.plot(*layout.to_world(every_a, np.full_like(every_a, offset)), color="tab:green", lw=3, alpha=0.5)
    top.plot(*layout.to_world(every_a, np.full_like(every_a, run.midline)), "k--", lw=1, label="midline")
    for index, trial in enumerate(run.trials):
        xs, ys = zip(*trial.path, strict=True)
        top.plot(xs, ys, lw=1.2, label=f"trial {index + 1}" if index < 5 else None)
        along, _ = layout.to_rows(np.asarray(xs), np.asarray(ys))
        error.plot(along, 100 * np.asarray(trial.errors), lw=1.2)
    shown = f", seed {run.seed} (the first of {len(result.runs)})" if len(result.runs) > 1 else ""
    top.set(title=f"{result.config.world} rows, {result.model}{shown}: top view (rows in green)", xlabel="x [m]",
            ylabel="y [m]")
    top.set_aspect("equal", adjustable="datalim")
    top.legend(fontsize=7, loc="upper left")
    limit = 100 * clearance(run.world)
    error.axhline(0, color="k", ls="--", lw=1)
    for sign in (-1, 1):
        error.axhline(sign * limit, color="tab:red", lw=0.8)
    summary = result.summary()
    spread = f" +- {100 * summary['mae_std_m']:.1f} over {len(result.runs)} seeds" if len(result.runs) > 1 else ""
    error.set(title=f"lateral error to the midline: MAE {100 * summary['mae_m']:.1f}{spread} cm (paper, Gazebo: "
                    f"{100 * summary['paper_mae_m']:.2f} cm); red: canopy contact", xlabel="along the row [m]",
              ylabel="error [cm] (left > 0)")
    figure.tight_layout()
    return figures.write_figure(path, figure)


def write_video(frames: list, path: str | Path, fps: float) -> Path:
    """The controller's (RGB, mask) frames with the mask it acted on tinted over them, as an MP4."""
    return figures.write_video(path, (paint(rgb, [(mask, (255, 0, 255))], 0.4) for rgb, mask in frames), fps)
