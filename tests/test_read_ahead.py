"""The read-ahead thread of `vinetrain control`: order, errors where they happened, bounded, stoppable; and the
loop's stage times with it."""

from __future__ import annotations

import json
import threading
import time

import pytest
from typer.testing import CliRunner

from vinetrain.control.run import sequence
from vinetrain.core.errors import VinetrainError
from vinetrain.core.io import read_csv
from vinetrain.core.read_ahead import read_ahead


def test_items_come_in_order_and_all_of_them():
    assert list(read_ahead(iter(range(1000)), depth=3)) == list(range(1000))
    assert list(read_ahead([], depth=1)) == []


def test_an_error_of_the_iterator_is_raised_at_its_item():
    def items():
        yield from (0, 1, 2)
        raise ValueError("frame 3 is damaged")

    got = []
    with pytest.raises(ValueError, match="frame 3 is damaged"):
        for item in read_ahead(items(), depth=2):
            got.append(item)
    assert got == [0, 1, 2]


def test_the_thread_keeps_at_most_depth_items_ahead_and_stops_with_the_loop():
    made = []

    def items():
        for index in range(100):
            made.append(index)
            yield index

    ahead = []
    for item in read_ahead(items(), depth=4):
        time.sleep(0.01)  # a slow network: the reader fills the queue and waits
        # Made: the items taken, the queue's 4, and one in the reader's hand waiting for room.
        ahead.append(len(made) - (item + 1))
        if item == 20:
            break
    assert max(ahead) <= 4 + 1 and max(ahead) >= 3
    time.sleep(0.2)
    assert len(made) <= 21 + 4 + 1  # nothing more was made once the loop had gone
    assert not any(t.name == "vinetrain-read-ahead" for t in threading.enumerate())


def test_depth_below_one_is_refused():
    with pytest.raises(VinetrainError, match="at least 1"):
        list(read_ahead([1], depth=0))


def test_control_gives_the_same_commands_with_and_without_read_ahead_and_reports_its_stages(
        monkeypatch, tmp_path):
    from test_control import GreenPredictor

    from vinetrain.synth import SynthConfig, synth

    synth(tmp_path / "s", SynthConfig(sites=["baone"], frames=8, width=224, height=224, seed=5))
    site = tmp_path / "s" / "baone"
    monkeypatch.setattr(sequence, "load_model", lambda *_: GreenPredictor())
    runs = {ahead: sequence.control(tmp_path / f"c{ahead}.csv", model="green", rgb=site / "images",
                                    depth=site / "depth", json_path=tmp_path / f"c{ahead}.json", read_ahead=ahead)
            for ahead in (0, 3)}
    assert (tmp_path / "c0.csv").read_bytes() == (tmp_path / "c3.csv").read_bytes()
    assert len(read_csv(tmp_path / "c3.csv")) == 24
    for ahead, run in runs.items():
        timing = json.loads((tmp_path / f"c{ahead}.json").read_text())
        assert timing["frames"] == 24 and timing["read_ahead"] == ahead and timing["faults"] == sum(
            int(row["fault"]) for row in run.rows)
        assert timing["frames_per_second"] == pytest.approx(24 / timing["seconds"], rel=0.01)
        stages = timing["stages"]
        assert list(stages) == ["read", "prepare", "wait", "network", "controller", "record"]
        # The loop's stages are disjoint stretches of the wall time, so their shares add up to at most 1.
        loop = sum(stages[s]["share"] for s in ("wait", "network", "controller", "record"))
        assert 0.5 < loop <= 1.0 + 1e-3
        assert all(value["ms"] > 0 for value in stages.values())
        assert {value["thread"] for value in stages.values()} == ({"loop"} if ahead == 0 else {"loop", "reader"})
    # Without read-ahead every stage is a disjoint stretch of the loop's time (issue 32: they summed to 150%).
    quiet = runs[0].timing["stages"]
    assert 0.5 < sum(value["share"] for value in quiet.values()) <= 1.0 + 1e-3


def test_read_ahead_below_zero_and_a_json_that_is_not_json_are_refused(tmp_path):
    with pytest.raises(VinetrainError, match="--read-ahead"):
        sequence.control(tmp_path / "c.csv", masks=tmp_path, read_ahead=-1)
    with pytest.raises(VinetrainError, match="--json"):
        sequence.control(tmp_path / "c.csv", masks=tmp_path, json_path=tmp_path / "t.txt")


def test_threads_reach_the_runtime_and_leave_the_commands_as_they_were(trained, tmp_path):
    """--threads sets the network's CPU threads (the cores the reader thread then has to itself); the commands
    do not depend on it, and the CSV records it."""
    import torch

    from vinetrain.cli import app
    from vinetrain.export.exporter import export
    from vinetrain.runtime.predictor import load_model
    from vinetrain.synth import SynthConfig, synth

    onnx_file = export(trained.checkpoint, tmp_path / "m.onnx", trained.ds).path
    assert load_model(onnx_file, "cpu", threads=1).session.get_session_options().intra_op_num_threads == 1
    assert load_model(onnx_file, "cpu").session.get_session_options().intra_op_num_threads == 0  # ORT's own
    before = torch.get_num_threads()
    try:
        load_model(trained.checkpoint, "cpu", threads=1)
        assert torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(before)
    with pytest.raises(VinetrainError, match="--threads 0"):
        load_model(onnx_file, "cpu", threads=0)

    synth(tmp_path / "s", SynthConfig(sites=["baone"], frames=3, width=96, height=96, seed=5))
    site = tmp_path / "s" / "baone"
    commands = {}
    for threads in ([], ["--threads", "1"]):
        out = tmp_path / f"c{len(threads)}.csv"
        done = CliRunner().invoke(app, ["control", "--model", str(onnx_file), "--rgb", str(site / "images"),
                                        "--depth", str(site / "depth"), "--out", str(out), "--device", "cpu",
                                        *threads])
        assert done.exit_code == 0, done.output
        settings_line, *commands[len(threads)] = out.read_text().splitlines()
        assert json.loads(settings_line.removeprefix("# settings: "))["threads"] == (1 if threads else None)
    assert commands[0] == commands[2] and len(commands[0]) == 1 + 9
    refused = CliRunner().invoke(app, ["control", "--model", str(onnx_file), "--rgb", str(site / "images"),
                                       "--out", str(tmp_path / "bad.csv"), "--threads", "0"])
    assert refused.exit_code == 2 and "threads" in refused.output and not (tmp_path / "bad.csv").exists()


def test_more_threads_than_cores_and_a_huge_read_ahead_are_refused_before_work(tmp_path):
    """Issue 32, item 15: `--threads 256` ran at 0.5 frames/s without a word, `--read-ahead 100000` would hold
    that many frames; control, simulate and ros-node refuse them as bench does, before any work."""
    from test_bad_input import check_clean_failure

    from vinetrain.core.parallel import usable_cores
    from vinetrain.ros_node import NodeSettings

    cores = usable_cores()
    out = tmp_path / "c.csv"
    for args in (["control", "--masks", tmp_path, "--out", out, "--threads", cores + 1],
                 ["simulate", "--oracle", "--json", out.with_suffix(".json"), "--threads", cores + 1]):
        line = check_clean_failure([str(a) for a in args], out if args[0] == "control" else out.with_suffix(".json"))
        assert f"threads = {cores + 1} is more than the {cores} cores here" in line, line
    with pytest.raises(VinetrainError, match=f"threads = {cores + 1} is more than"):
        NodeSettings(threads=cores + 1)
    assert NodeSettings(threads=cores).threads == cores
    line = check_clean_failure(["control", "--masks", str(tmp_path), "--out", str(out), "--read-ahead", "100000"], out)
    assert "--read-ahead 100000: give 0 (off) to 64 frames" in line, line
