"""`vinetrain simulate`: the unicycle, the closed loop on straight and curved rows, the MAE, the outputs."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from vinetrain.cli import app
from vinetrain.sim import robot
from vinetrain.sim.loop import SimConfig, simulate

runner = CliRunner()


def test_unicycle_moves_on_the_exact_arc():
    rng = np.random.default_rng(0)
    start = robot.State(0.0, 0.0, 0.0)
    straight = robot.step(start, 1.0, 0.0, 2.0, rng, 0.0, 0.0)
    assert (straight.x, straight.y, straight.yaw) == pytest.approx((2.0, 0.0, 0.0))
    # A quarter circle of radius 1: v = 1 m/s, w = +1 rad/s (left) for pi/2 s ends at (1, 1) facing +y.
    turned = robot.step(start, 1.0, 1.0, math.pi / 2, rng, 0.0, 0.0)
    assert (turned.x, turned.y, turned.yaw) == pytest.approx((1.0, 1.0, math.pi / 2))


@pytest.mark.slow
@pytest.mark.parametrize(("world", "limit"), [("straight", 0.05), ("curved", 0.12)])
def test_oracle_masks_keep_the_robot_near_the_midline(world, limit):
    result = simulate(None, SimConfig(world=world, trials=2, row_length=10.0))
    summary = result.summary()
    assert summary["completed"] == 2 and summary["fault_rate"] == 0.0
    assert summary["mae_m"] <= limit
    for trial in result.trials:
        along = result.world.layout.to_rows(*np.asarray(trial.path).T)[0]
        assert along[-1] >= 8.0 + 10.0  # it reached the end of the row
        # The MAE is the mean absolute lateral distance to the midline, from the row geometry.
        _, across = result.world.layout.to_rows(*np.asarray(trial.path).T)
        assert trial.mae == pytest.approx(np.mean(np.abs(across - result.midline)))


def test_simulate_command_writes_json_and_plot(tmp_path):
    result = runner.invoke(app, ["simulate", "--oracle", "--trials", "1", "--row-length", "3", "--json",
                                 str(tmp_path / "s.json"), "--plot", str(tmp_path / "s.png")])
    assert result.exit_code == 0, result.output
    summary = json.loads((tmp_path / "s.json").read_text())
    assert {"mae_m", "fault_rate", "completed", "trials"} <= set(summary) and summary["trials"] == 1
    # The command's options reach the simulation: the same run through the API gives the same figures.
    assert summary == json.loads(json.dumps(simulate(None, SimConfig(trials=1, row_length=3.0)).summary()))
    assert summary["world"] == "straight" and summary["model"] == "oracle" and summary["completed"] == 1
    assert (tmp_path / "s.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize(("args", "message"), [
    (["--oracle", "--model", "m.onnx"], "either --model or --oracle"),
    ([], "either --model or --oracle"),
    (["--oracle", "--world", "spiral"], "world = 'spiral' is not one of straight, curved"),
    (["--oracle", "--trials", "0"], "trials = 0 is out of range"),
    (["--oracle", "--curve-radius", "5"], "too tight"),
])
def test_bad_options(args, message):
    result = runner.invoke(app, ["simulate", *args])
    assert result.exit_code == 2 and message in result.output, result.output
