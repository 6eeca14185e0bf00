"""`vinetrain simulate` over files: the model loaded, the closed loop driven (vinetrain.sim.loop), and its summary,
path plot and video written. Every output is checked before the drive, so that a bad path costs no minutes."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from vinetrain.core.figures import check_figure_path, check_video_path
from vinetrain.core.io import check_outputs, write_json
from vinetrain.core.run import RunOptions
from vinetrain.runtime.predictor import ModelSpec, load_model
from vinetrain.sim.loop import SimConfig, SimResult, simulate
from vinetrain.sim.plot import plot_paths, write_video


@dataclass(frozen=True)
class SimRun:
    result: SimResult
    summary: dict
    written: list[Path] = field(default_factory=list)  # the JSON, plot and video, in that order, those asked for


def run_simulation(model: Path | None, config: SimConfig, run: RunOptions | None = None, *,
                   json_path: Path | None = None, plot: Path | None = None, video: Path | None = None) -> SimRun:
    """Drive with the network `model`, or with the renderer's true masks when `model` is None (the oracle)."""
    run = run or RunOptions()
    if video is not None:
        check_video_path(video)  # before the drive, not after it
    check_outputs({"--json": json_path, "--plot": plot, "--video": video}, [model], run.overwrite)
    check_figure_path("--plot", plot)
    frames: list | None = [] if video is not None else None
    predictor = None if model is None else load_model(ModelSpec(model, run.device, config.runtime, config.threads))
    result = simulate(predictor, config, frames)
    summary = result.summary()
    written = []
    if json_path is not None:
        written.append(write_json(json_path, summary))
    if plot is not None:
        written.append(plot_paths(result, plot))
    if video is not None and frames:
        written.append(write_video(frames, video, config.rate_hz))
    return SimRun(result, summary, written)


def headline(config: SimConfig, summary: dict) -> str:
    """The one line a drive is told by: its MAE beside the paper's, the rows completed and the fault rate."""
    spread = f" +- {summary['mae_std_m']:.4f} (std over {config.seeds} seeds)" if config.seeds > 1 else ""
    mae = f"MAE {summary['mae_m']:.4f}{spread} m (paper {summary['paper_mae_m']} m)"
    if not summary["completed"]:  # the error of a robot that stopped short is no path's, beside the paper's
        mae = (f"no row completed: the robot drove {summary['driven_m']:.1f} of {config.row_length:g} m on "
               f"average, so there is no MAE to set beside the paper's (its error: {summary['mae_m']:.4f} m)")
    return (f"{config.world} {config.layout} rows, {config.controller}, {summary['model']}: {mae}, "
            f"{summary['completed']}/{summary['trials']} rows completed, fault rate {summary['fault_rate']:.1%}")
