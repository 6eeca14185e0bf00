"""`vinetrain simulate`: the unicycle, the closed loop on straight and curved rows, the MAE, the outputs."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from vinetrain.cli import app
from vinetrain.core.errors import VinetrainError
from vinetrain.sim import robot
from vinetrain.sim.loop import SimConfig, build_world, simulate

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
    run = result.runs[0]
    for trial in run.trials:
        along = run.world.layout.to_rows(*np.asarray(trial.path).T)[0]
        assert along[-1] >= 8.0 + 10.0  # it reached the end of the row
        # The MAE is the mean absolute lateral distance to the midline, from the row geometry.
        _, across = run.world.layout.to_rows(*np.asarray(trial.path).T)
        assert trial.mae == pytest.approx(np.mean(np.abs(across - run.midline)))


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


def test_seeds_are_runs_of_their_own_and_the_mae_is_their_mean_and_std():
    config = SimConfig(trials=1, row_length=2.0)
    result = simulate(None, dataclasses.replace(config, seed=3, seeds=2))
    summary = result.summary()
    assert summary["seeds"] == [3, 4] and summary["trials"] == 2
    # Each seed's run is the run of that seed alone: its own world, starts and noise.
    alone = [simulate(None, dataclasses.replace(config, seed=seed)).summary() for seed in (3, 4)]
    assert summary["mae_per_seed_m"] == [one["mae_m"] for one in alone]
    assert alone[0]["mae_std_m"] is None  # no spread from one seed
    assert summary["mae_m"] == pytest.approx(np.mean(summary["mae_per_seed_m"]))
    assert summary["mae_std_m"] == pytest.approx(np.std(summary["mae_per_seed_m"], ddof=1))
    assert summary["mae_per_seed_m"][0] != summary["mae_per_seed_m"][1]


def test_outputs_are_checked_before_the_drive(tmp_path):
    model = tmp_path / "m.onnx"
    model.write_bytes(b"stands for a model; never read")
    existing = tmp_path / "s.json"
    existing.write_text("{}")
    cases = [
        (["--model", model, "--json", model], "the output is the input"),
        (["--json", tmp_path / "a.json", "--plot", tmp_path / "a.json"], "the same path as --json"),
        (["--json", existing], "exists (pass --overwrite"),
        (["--video", tmp_path / "v.gif"], "name the file with a .mp4 suffix"),
        (["--video", tmp_path / "v"], "name the file with a .mp4 suffix"),
    ]
    for args, message in cases:
        oracle = [] if "--model" in args else ["--oracle"]
        result = runner.invoke(app, ["simulate", *oracle, *map(str, args)])
        assert result.exit_code == 2 and message in result.output, (args, result.output)
        assert "rows completed" not in result.output  # refused before the drive
    assert model.read_bytes() == b"stands for a model; never read" and existing.read_text() == "{}"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.onnx", "s.json"]
    result = runner.invoke(app, ["simulate", "--oracle", "--trials", "1", "--row-length", "1", "--json", str(existing),
                                 "--overwrite"])
    assert result.exit_code == 0 and json.loads(existing.read_text())["trials"] == 1, result.output


@pytest.mark.parametrize(("args", "message"), [
    (["--oracle", "--model", "m.onnx"], "either --model or --oracle"),
    ([], "either --model or --oracle"),
    (["--oracle", "--world", "spiral"], "world = 'spiral' is not one of straight, curved"),
    (["--oracle", "--trials", "0"], "trials = 0 is out of range"),
    (["--oracle", "--seeds", "0"], "seeds = 0 is out of range"),
    (["--oracle", "--curve-radius", "5"], "too tight"),
    (["--oracle", "--layout", "espalier"], "'espalier'"),
    (["--oracle", "--controller", "segmax"], "'segmax'"),
])
def test_bad_options(args, message):
    result = runner.invoke(app, ["simulate", *args])
    assert result.exit_code == 2 and message in result.output, result.output


def test_the_controller_settings_reach_the_closed_loop():
    def top_speed(config: SimConfig) -> float:
        (trial,) = simulate(None, config).trials
        steps = np.diff(np.asarray(trial.path), axis=0)
        return float(np.hypot(steps[:, 0], steps[:, 1]).max() * config.camera_fps)

    quiet = dict(trials=1, row_length=3.0, speed_noise=0.0, turn_noise=0.0)
    assert top_speed(SimConfig(**quiet)) > 0.6  # the paper's v_max of 1 m/s, approached after the EMA's ramp
    assert top_speed(SimConfig(**quiet, v_max=0.4)) <= 0.4 + 1e-9


def test_the_field_world_is_driven_and_the_json_records_the_settings(tmp_path):
    """`--realism field` renders the field world in the loop (the oracle sees its true masks, so it still drives
    the row), and the JSON records every setting, which `--config` takes back."""
    out = tmp_path / "field.json"
    result = runner.invoke(app, ["simulate", "--oracle", "--trials", "1", "--row-length", "3", "--realism", "field",
                                 "--v-max", "0.6", "--json", str(out)])
    assert result.exit_code == 0, result.output
    summary = json.loads(out.read_text())
    assert summary["completed"] == 1
    assert summary["settings"] == {**dataclasses.asdict(SimConfig(trials=1, row_length=3.0, realism="field",
                                                                  v_max=0.6)), "threshold": None}
    again = tmp_path / "again.json"
    assert runner.invoke(app, ["simulate", "--oracle", "--config", str(out), "--json", str(again)]).exit_code == 0
    assert json.loads(again.read_text()) == summary
    assert [build_world(SimConfig(realism=level), 0).realism for level in ("clean", "field")] == ["clean", "field"]


@pytest.mark.slow
def test_segmin_drives_a_pergola_row_where_spc_finds_no_corridor(tmp_path):
    """Under the pergola's canopy every column holds leaves: SPC faults on nearly every frame (and, holding its first
    command, the robot at rest, never starts), SegMin steers to the thinnest near canopy and completes the row."""
    out = tmp_path / "pergola.json"
    result = runner.invoke(app, ["simulate", "--oracle", "--layout", "pergola", "--controller", "segmin",
                                 "--trials", "1", "--row-length", "8", "--json", str(out)])
    assert result.exit_code == 0, result.output
    summary = json.loads(out.read_text())
    assert (summary["layout"], summary["controller"]) == ("pergola", "segmin")
    assert summary["completed"] == 1 and summary["fault_rate"] == 0.0 and summary["mae_m"] <= 0.10
    assert summary["settings"]["controller"] == "segmin" and summary["settings"]["layout"] == "pergola"
    spc = simulate(None, SimConfig(layout="pergola", trials=1, row_length=8.0, time_limit_factor=1.0)).summary()
    assert spc["completed"] == 0 and spc["fault_rate"] > 0.9
    assert build_world(SimConfig(layout="orchard"), 0).layout.style.name == "orchard"


def test_the_layout_matrix_runs_each_combination_as_simulate_does_and_tabulates_it():
    from vinetrain.sim.matrix import closed_loop_matrix, markdown

    base = SimConfig(trials=1, row_length=2.0)
    seen = []
    rows = closed_loop_matrix(None, base, layouts=("pergola",), controllers=("spc", "segmin"),
                              worlds=("straight",), masks=("true",), done=seen.append)
    assert seen == rows and [(r["controller"], r["masks"]) for r in rows] == [("spc", "true"), ("segmin", "true")]
    # Each row is simulate's own figures for that combination.
    alone = simulate(None, dataclasses.replace(base, layout="pergola", controller="segmin")).summary()
    assert {key: alone[key] for key in ("mae_m", "completed", "fault_rate")} == {
        key: rows[1][key] for key in ("mae_m", "completed", "fault_rate")}
    assert rows[0]["completed"] == 0 and rows[0]["fault_rate"] > 0.9
    table = markdown(rows).splitlines()
    assert table[0] == "| layout | controller | straight, true masks |"
    spc, segmin = rows
    assert table[2] == f"| pergola | spc | {spc['mae_m']:.3f} m, 0/1, faults {100 * spc['fault_rate']:.1f}% |"
    assert table[3].startswith(f"| pergola | segmin | {segmin['mae_m']:.3f} m, 1/1, faults ")
    with pytest.raises(VinetrainError, match="needs a network"):
        closed_loop_matrix(None, base, masks=("network",))


def test_runs_in_two_processes_give_what_they_give_one_after_the_other():
    from vinetrain.sim.loop import simulate_all

    jobs = [(None, SimConfig(trials=1, row_length=2.0, world=world)) for world in ("straight", "curved")]
    apart, together = simulate_all(jobs, workers=2), [simulate(None, config) for _, config in jobs]
    assert [r.summary() for r in apart] == [r.summary() for r in together]
    assert [r.config.world for r in apart] == ["straight", "curved"]


def test_a_robot_that_completes_no_row_gets_no_mae_beside_the_paper_s(tmp_path):
    """Issue 32, item 16: under a pergola SPC finds no corridor and the robot never starts; its tiny "MAE" was
    printed beside the paper's as if it had driven. And a speed no Jackal reaches is refused."""
    out = tmp_path / "s.json"
    result = runner.invoke(app, ["simulate", "--oracle", "--layout", "pergola", "--trials", "1", "--row-length", "2",
                                 "--time-limit-factor", "1", "--json", str(out)])
    assert result.exit_code == 0, result.output
    summary = json.loads(out.read_text())
    assert summary["completed"] == 0 and summary["driven_m"] < 2.0
    assert f"no row completed: the robot drove {summary['driven_m']:.1f} of 2 m" in result.output, result.output
    assert "MAE 0" not in result.output and "paper 0" not in result.output
    refused = runner.invoke(app, ["simulate", "--oracle", "--v-max", "100"])
    assert refused.exit_code == 2 and "v_max = 100.0 is out of range (0.0, 2.0]" in refused.output, refused.output
