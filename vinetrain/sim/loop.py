"""`vinetrain simulate`: the closed loop of the paper's Gazebo evaluation on the synthetic vineyard.

Every trial starts the robot a few metres into the central corridor of a straight or curved world, slightly off
the midline and askew, and drives it to the end of `row_length` metres:

    physics at the camera rate (30 Hz): the unicycle integrates the current command, with actuation noise;
    controller at `rate_hz` (5 Hz, the paper's): the world renders RGB-D from the robot's camera (with the
    bumpy terrain's pitch and roll), the pipeline (network or oracle masks, fusion, depth cut, SPC, EMA) gives
    the next command.

The error is the robot's lateral distance to the corridor's midline, from the row geometry, at every physics
step; the trial's MAE is its mean absolute value, as the paper reports it. A trial is completed when the robot
reaches the end of the row within the time limit without touching a plant (its side within the canopy of a row).
The oracle uses the renderer's true canopy masks: the controller's own limit, without segmentation errors.

The MAE depends on the seed (the world's plants, the starts, the noise, the terrain) more than on the trials of
one seed: with `seeds` > 1 each seed is a run of its own, and the figure is the mean +- sample std of the runs'
MAEs.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import ClassVar, Literal, get_args

import numpy as np

from vinetrain.control.run.pipeline import FramePipeline
from vinetrain.control.settings import SPCSettings
from vinetrain.control.spc import FaultPolicy
from vinetrain.core import paper
from vinetrain.core.config import at_least, in_range, setting
from vinetrain.core.errors import VinetrainError
from vinetrain.core.parallel import check_workers, map_ordered
from vinetrain.core.progress import track
from vinetrain.runtime.predictor import ModelSpec, Predictor, load_model
from vinetrain.sim import robot
from vinetrain.synth import Wobble
from vinetrain.world import Motion, Pose, World, make_world, render
from vinetrain.world.field import Realism
from vinetrain.world.overhead import Layout

SOURCE = "simulation settings"
RowShape = Literal["straight", "curved"]
WORLDS: tuple[RowShape, ...] = get_args(RowShape)
START_A_M = 8.0  # far enough into the rows that the camera looks down a corridor


@dataclass(frozen=True)
class SimConfig(SPCSettings):
    """The world, the robot and, from SPCSettings, the controller's parameters (the same as `control`'s)."""

    source: ClassVar[str] = SOURCE
    world: RowShape = setting("straight", "straight or curved rows.")
    layout: Layout = setting("vsp", "Row layout: vsp (open rows, sky over the corridor), pergola or orchard (the "
                             "canopy closes overhead: SPC finds no corridor, use --controller segmin or segmind).")
    realism: Realism = setting(
        "clean", "How the world looks: clean, field (what footage has: leaves, sun and shadows, exposure, weeds, "
        "RealSense-like depth, motion blur; docs/synthetic.md) or photo (field with real rows' camera, lens and "
        "growth stages; docs/real_rows.md).")
    trials: int = setting(5, "Trials, each from its own random start.")
    seed: int = setting(0, "Seed of the world, the starts, the noise and the terrain (the first, with seeds > 1).")
    seeds: int = setting(1, "Runs of `trials` each, on seeds seed, seed + 1, ...: the MAE is then their mean +- "
                         "std (it moves by seed; use 10 or more for a figure).")
    site: str = setting("baone", "Synthetic site (the demo model is trained on grugliasco, so baone is unseen).")
    row_length: float = setting(20.0, "Metres to drive along the row.")
    curve_radius: float = setting(30.0, "Radius of the curved world's rows in metres (> 0 bends left).")
    rate_hz: float = setting(5.0, "Controller rate (the paper's: 5 Hz).")
    camera_fps: float = setting(float(paper.CAMERA_FPS), "Camera and physics rate.")
    image_size: int = setting(paper.INPUT_SIZE, "Side of the rendered square frames.")
    start_offset_m: float = setting(0.02, "Standard deviation of the start's lateral offset from the midline.")
    start_heading_deg: float = setting(0.5, "Standard deviation of the start's heading error.")
    speed_noise: float = setting(0.05, "Actuation noise: relative standard deviation of the speed.")
    turn_noise: float = setting(0.02, "Actuation noise: standard deviation of the turn rate, rad/s.")
    bump_deg: float = setting(1.0, "Terrain pitch and roll of the camera, degrees.")
    time_limit_factor: float = setting(4.0, "A trial fails after row_length / v_max times this many seconds.")
    on_fault: FaultPolicy = setting("hold", "On a frame without a corridor: hold the last command, or stop (a "
                                    "stopped robot sees the same frame again and may stay).")

    def __post_init__(self) -> None:
        super().__post_init__()  # and the choices of every field, from their types
        at_least(SOURCE, "trials", self.trials, 1)
        at_least(SOURCE, "seeds", self.seeds, 1)
        in_range(SOURCE, "row_length", self.row_length, 1.0, 100.0)
        in_range(SOURCE, "v_max", self.v_max, 0.0, robot.JACKAL_MAX_SPEED_M_S, low_open=True)
        in_range(SOURCE, "rate_hz", self.rate_hz, 0.0, self.camera_fps, low_open=True)
        in_range(SOURCE, "image_size", self.image_size, 32, 1024)
        if abs(self.curve_radius) < 15.0:
            raise VinetrainError(f"{SOURCE}: curve_radius = {self.curve_radius} is too tight (|r| >= 15 m)")
        for name in ("start_offset_m", "start_heading_deg", "speed_noise", "turn_noise", "bump_deg"):
            in_range(SOURCE, name, getattr(self, name), 0.0, 10.0)


@dataclass
class Trial:
    path: list[tuple[float, float]] = field(default_factory=list)  # world x, y at every physics step
    errors: list[float] = field(default_factory=list)  # lateral distance to the midline, metres (left > 0)
    frames: int = 0  # controller steps
    faults: int = 0
    completed: bool = False
    touched: bool = False
    driven_m: float = 0.0  # along the row, from the start

    @property
    def mae(self) -> float:
        return float(np.mean(np.abs(self.errors))) if self.errors else math.nan


@dataclass(frozen=True)
class SeedRun:
    seed: int
    world: World
    midline: float  # l of the corridor's midline
    trials: list[Trial]

    @property
    def mae(self) -> float:
        return float(np.mean([t.mae for t in self.trials]))


@dataclass(frozen=True)
class SimResult:
    runs: list[SeedRun]  # one per seed
    config: SimConfig
    model: str
    threshold: float | None  # the masks' (None: oracle masks)

    @property
    def trials(self) -> list[Trial]:
        return [trial for run in self.runs for trial in run.trials]

    def summary(self) -> dict:
        trials = self.trials
        frames = sum(t.frames for t in trials)
        per_seed = [run.mae for run in self.runs]
        return {"mae_m": float(np.mean(per_seed)),
                # the sample std over seeds; none from one seed
                "mae_std_m": float(np.std(per_seed, ddof=1)) if len(per_seed) > 1 else None,
                "fault_rate": sum(t.faults for t in trials) / frames if frames else 0.0,
                "completed": sum(t.completed for t in trials), "trials": len(trials),
                "driven_m": float(np.mean([t.driven_m for t in trials])),
                "world": self.config.world, "layout": self.config.layout,
                "controller": self.config.controller, "model": self.model,
                "seeds": [run.seed for run in self.runs], "mae_per_seed_m": per_seed,
                "mae_per_trial_m": [t.mae for t in trials],
                "paper_mae_m": paper.CLOSED_LOOP_MAE_M[self.config.world],
                "settings": self.config.record(self.threshold)}


def build_world(config: SimConfig, seed: int) -> World:
    radius = config.curve_radius if config.world == "curved" else None
    return make_world(config.site, seed, curve_radius=radius, length=START_A_M + config.row_length + 30.0,
                      realism=config.realism, layout=config.layout)


def clearance(world: World) -> float:
    """How far from the midline the robot's side may go before it touches the nearest canopy."""
    thickest = max(world.appearance.canopy_thickness)
    return world.layout.spacing / 2 - thickest / 2 - robot.JACKAL_HALF_WIDTH_M


def simulate(predictor: Predictor | None, config: SimConfig = SimConfig(), video: list | None = None) -> SimResult:
    """Run the trials of every seed with `predictor` (None: oracle masks). The first seed's frames go to `video`
    (a list) when given."""
    seeds = range(config.seed, config.seed + config.seeds)
    runs = [_seed_run(predictor, config, seed, video if seed == config.seed else None) for seed in seeds]
    threshold = FramePipeline(predictor, threshold=config.threshold).threshold
    return SimResult(runs, config, "oracle" if predictor is None else predictor.name, threshold)


SimJob = tuple[ModelSpec | None, SimConfig]  # a model to load (None: the oracle's true masks) and its settings


def simulate_all(jobs: Sequence[SimJob], workers: int = 1) -> list[SimResult]:
    """simulate() of every job, in order, over `workers` processes (0: every core); each process loads its job's
    model, on one runtime thread when there are several processes, so that they do not fight over the cores."""
    workers = min(check_workers(workers), max(1, len(jobs)))
    if workers == 1:
        return [simulate(None if spec is None else load_model(spec), config) for spec, config in jobs]
    one_thread = [(None if spec is None else dataclasses.replace(spec, threads=1), config) for spec, config in jobs]
    return map_ordered(_simulate_job, one_thread, workers, f"closed loop, {len(jobs)} runs")


def _simulate_job(job: SimJob) -> SimResult:
    spec, config = job
    return simulate(None if spec is None else load_model(spec), config)


def _seed_run(predictor: Predictor | None, config: SimConfig, seed: int, video: list | None) -> SeedRun:
    world = build_world(config, seed)
    midlines = world.layout.corridor_midlines()
    midline = float(midlines[len(midlines) // 2])
    title = f"simulating {config.world} {config.layout} rows, {config.controller}"
    title += f", seed {seed}" if config.seeds > 1 else ""
    trials = [_trial(world, predictor, config, seed, index, midline, video)
              for index in track(range(config.trials), title, total=config.trials)]
    return SeedRun(seed, world, midline, trials)


def _trial(world: World, predictor: Predictor | None, config: SimConfig, seed: int, index: int, midline: float,
           video: list | None) -> Trial:
    rng = np.random.default_rng([seed, index])
    layout = world.layout
    offset = config.start_offset_m * rng.standard_normal()
    heading = math.radians(config.start_heading_deg) * rng.standard_normal()
    start = layout.pose_on_midline(START_A_M, offset=offset, yaw_offset=heading)
    state = robot.State(start.x, start.y, start.yaw)
    pitch = Wobble.draw(rng, math.radians(config.bump_deg), (0.4, 2.0))
    roll = Wobble.draw(rng, math.radians(config.bump_deg), (0.5, 2.5))
    pipeline = FramePipeline(predictor, config.spc(), config.on_fault, mask_size=(config.image_size,) * 2,
                             threshold=config.threshold)
    dt = 1.0 / config.camera_fps
    every = max(1, round(config.camera_fps / config.rate_hz))
    steps = int(config.time_limit_factor * config.row_length / config.v_max / dt)
    limit, trial, command = clearance(world), Trial(), (0.0, 0.0)
    travelled = 0.0
    for step_index in range(steps):
        along, across = (float(v) for v in layout.to_rows(state.x, state.y))
        trial.driven_m = along - START_A_M
        error = across - midline
        trial.path.append((state.x, state.y))
        trial.errors.append(error)
        if abs(error) > limit:
            trial.touched = True
            break
        if along >= START_A_M + config.row_length:
            trial.completed = True
            break
        if step_index % every == 0:
            pose = Pose(state.x, state.y, state.yaw, pitch(travelled), roll(travelled))
            motion = Motion(speed=command[0], yaw_rate=command[1])  # what blurs the frame while it is exposed
            rgb, depth, truth = render(world, pose, (config.image_size, config.image_size), rng=rng, motion=motion)
            result, mask = pipeline.step_mask(truth, depth) if predictor is None else pipeline.step(rgb, depth)
            trial.frames += 1
            trial.faults += int(result.fault)
            command = (result.v_x, result.w_z)
            if video is not None:
                video.append((rgb, mask))
        before = state
        state = robot.step(state, *command, dt, rng, config.speed_noise, config.turn_noise)
        travelled += math.hypot(state.x - before.x, state.y - before.y)
    return trial
