"""A controller that sees nothing stops the robot: a blind model (all background) and white frames give zero
velocity on every frame and a 100% fault rate in `control`, Table II and the ROS node."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from onnx_models import conv_model
from test_control import GreenPredictor
from typer.testing import CliRunner

from vinetrain.cli import app
from vinetrain.control.run import sequence, table2
from vinetrain.control.run.pipeline import FramePipeline
from vinetrain.core.io import read_csv, read_json
from vinetrain.ros_node import NodeCore, NodeSettings
from vinetrain.synth import SynthConfig, synth

runner = CliRunner()


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    out = tmp_path_factory.mktemp("synth") / "s"
    synth(out, SynthConfig(sites=["baone"], frames=3, width=160, height=120, seed=1))
    return out / "baone"


@pytest.fixture(scope="module")
def blind(tmp_path_factory):
    # sigmoid(0.5 (r + g + b)) <= sigmoid(1.5) = 0.82 on inputs in [0, 1]: below the paper's 0.9 everywhere.
    return conv_model(tmp_path_factory.mktemp("model") / "blind.onnx", (1, 3, 224, 224))


def test_a_blind_model_stops_the_robot_on_every_frame(site, blind, tmp_path):
    out = tmp_path / "c.csv"
    result = runner.invoke(app, ["control", "--model", str(blind), "--rgb", str(site / "images"), "--depth",
                                 str(site / "depth"), "--out", str(out)])
    assert result.exit_code == 0, result.output
    rows = read_csv(out)
    assert len(rows) == 9 and "(9 fault frames)" in result.output
    assert all(r["fault"] == "1" and float(r["v_x"]) == float(r["w_z"]) == 0.0 and r["abscissa"] == "" for r in rows)


def test_white_frames_stop_a_model_that_sees_canopy_elsewhere(site, monkeypatch, tmp_path):
    monkeypatch.setattr(sequence, "load_model", lambda *_: GreenPredictor())
    seen = sequence.control(tmp_path / "seen.csv", model="green", rgb=site / "images", depth=site / "depth").rows
    # The stand-in finds the corridor of the centre drive (the folder's first frames; the jump to the left drive
    # loses it, as a new drive should start from rest).
    assert [r["fault"] for r in seen[:3]] == [0, 0, 0]
    white = tmp_path / "white"
    white.mkdir()
    for index in range(4):  # over-exposed: the camera sees white
        cv2.imwrite(str(white / f"w{index}.png"), np.full((120, 160, 3), 255, np.uint8))
    with pytest.warns(UserWarning, match="no --depth"):
        rows = sequence.control(tmp_path / "white.csv", model="green", rgb=white).rows
    assert [(r["fault"], r["v_x"], r["w_z"]) for r in rows] == [(1, "0.000000", "0.000000")] * 4


def test_table2_of_a_blind_model_is_all_faults(site, blind, tmp_path):
    result = runner.invoke(app, ["control-eval", "--model", str(blind), "--data", str(site), "--json",
                                 str(tmp_path / "t2.json")])
    assert result.exit_code == 0, result.output
    results = read_json(tmp_path / "t2.json")
    assert list(results) == ["settings", "centre", "left", "right"]
    for row in (results[orientation] for orientation in ("centre", "left", "right")):
        assert row["fault_rate"] == 1.0 and row["frames"] == 3
        assert row["abscissa_mean"] is None and row["v_x_mean"] is None
    assert "| centre | vinetrain | n/a | n/a | n/a | 100.00 | 3 |" in table2.markdown(results)


def test_the_ros_node_stops_on_white_frames():
    core = NodeCore(FramePipeline(GreenPredictor()), NodeSettings(depth_topic=""), clock=lambda: 0.0)
    for _ in range(3):
        core.on_rgb(0.0, np.full((224, 224, 3), 255, np.uint8))
        output = core.tick()
        assert output.reason == "fault" and (output.v_x, output.w_z) == (0.0, 0.0)


def test_a_blind_model_does_not_complete_a_closed_loop_row(blind, tmp_path):
    out = tmp_path / "sim.json"
    result = runner.invoke(app, ["simulate", "--model", str(blind), "--trials", "1", "--row-length", "2",
                                 "--json", str(out)])
    assert result.exit_code == 0, result.output
    summary = read_json(out)
    assert (summary["completed"], summary["trials"], summary["fault_rate"]) == (0, 1, 1.0)
