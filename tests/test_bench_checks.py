"""`vinetrain bench` and `bench-table` on odd input: outputs checked before any work, runs that measure nothing,
thread counts, duplicate rows, hand-edited rows, a SIGTERM."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import time

import onnx
import pytest
from onnx import TensorProto, helper
from typer.testing import CliRunner

from vinetrain.bench.run import BenchSettings, available_cores, bench
from vinetrain.cli import app
from vinetrain.core.errors import VinetrainError
from vinetrain.export.exporter import export

runner = CliRunner()
QUICK = ["--providers", "cpu", "--runs", "2", "--warmup", "0", "--min-seconds", "0", "--energy", "none",
         "--threads", "1"]


@pytest.fixture(scope="module")
def fp32(trained, tmp_path_factory):
    return export(trained.checkpoint, tmp_path_factory.mktemp("checks") / "fp32.onnx", trained.ds).path


@pytest.fixture(scope="module")
def rows_file(fp32, tmp_path_factory):
    path = tmp_path_factory.mktemp("rows") / "rows.json"
    result = runner.invoke(app, ["bench", str(fp32), *QUICK, "--json", str(path)])
    assert result.exit_code == 0, result.output
    return path


def digest(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def invoke(*args):
    result = runner.invoke(app, [str(a) for a in args])
    lines = result.output.strip().splitlines()
    return result.exit_code, lines


def refused(args, message):
    code, lines = invoke(*args)
    assert code == 2 and lines[-1].startswith("error: ") and message in lines[-1], lines
    assert not any("GO N ..." in line for line in lines), "the benchmark started before the outputs were checked"


def test_outputs_are_checked_before_the_run_and_inputs_are_never_written(fp32, rows_file, tmp_path):
    before = digest(fp32), digest(rows_file)
    refused(["bench", fp32, *QUICK, "--json", fp32], "the output is the input")
    refused(["bench", fp32, *QUICK, "--json", tmp_path / "a.json", "--plot", tmp_path / "a.json"], "the same path")
    refused(["bench-table", rows_file, "--markdown", rows_file], "the output is the input")
    log = tmp_path / "meter.csv"
    log.write_text("timestamp,watts\n")
    refused(["bench", fp32, *QUICK[:-4], "--threads", "1", "--energy", f"csv:{log}", "--markdown", log],
            "the output is the input")
    existing = tmp_path / "table.md"
    existing.write_text("mine\n")
    refused(["bench", fp32, *QUICK, "--markdown", existing], "exists (pass --overwrite")
    refused(["bench-table", rows_file, "--markdown", existing], "exists (pass --overwrite")
    assert (digest(fp32), digest(rows_file)) == before and existing.read_text() == "mine\n"
    code, lines = invoke("bench-table", rows_file, "--markdown", existing, "--overwrite")
    assert code == 0 and existing.read_text().startswith("| Device |"), lines


def nhwc_model(path):
    """A model that takes channels last, as a TensorFlow export does."""
    graph = helper.make_graph([helper.make_node("Identity", ["x"], ["y"])], "nhwc",
                              [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, 64, 64, 3])],
                              [helper.make_tensor_value_info("y", TensorProto.FLOAT, [1, 64, 64, 3])])
    onnx.save(helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)]), path)
    return path


@pytest.mark.parametrize(("args", "message"), [
    (["--batch", "2"], "exported at batch 1"),
    (["--providers", "tensorrt"], "no TensorrtExecutionProvider"),
])
def test_a_bench_that_measures_nothing_asked_for_fails(fp32, args, message):
    code, lines = invoke("bench", fp32, *QUICK, *args)
    assert code == 2 and lines[-1].startswith("error: bench: no row of the providers asked for could be measured")
    assert message in lines[-1]


def test_a_channels_last_model_is_no_row(tmp_path):
    with pytest.raises(VinetrainError, match=r"could be measured: .*N x 3 x H x W"):
        bench([nhwc_model(tmp_path / "nhwc.onnx")], BenchSettings(providers=["cpu"], runs=1, warmup=0,
                                                                   min_seconds=0.0, energy="none"))


def test_more_threads_than_cores_only_when_asked():
    cores = available_cores()
    with pytest.raises(VinetrainError, match=f"threads = {cores + 1} is more than the {cores} cores here"):
        BenchSettings(threads=cores + 1)
    assert BenchSettings(threads=cores + 1, allow_oversubscribe=True).threads == cores + 1
    code, lines = invoke("bench", "any.onnx", "--threads", cores + 1)
    assert code == 2 and "--allow-oversubscribe" in lines[-1]


def test_rows_record_threads_and_batch_and_a_provider_given_twice_is_one_row(fp32, rows_file, tmp_path):
    rows = bench([fp32], BenchSettings(providers=["cpu", "cpu"], runs=2, warmup=0, min_seconds=0.0, energy="none",
                                       threads=1))
    assert [(r.provider, r.graph_optimization) for r in rows] == [("onnxruntime-cpu", "N"), ("onnxruntime-cpu", "Y")]
    assert all(r.threads == 1 and r.batch == 1 for r in rows)
    # The same file twice: each row once; the table shows batch and threads.
    table = tmp_path / "t.md"
    code, lines = invoke("bench-table", rows_file, rows_file, "--markdown", table)
    assert code == 0, lines
    text = table.read_text().splitlines()
    assert text[0].startswith("| Device | Provider | GO | WP | Batch | Threads | Latency [ms]")
    body = [line for line in text[2:] if line.startswith("| ")]
    assert len(body) == 2 and all("| FP32 | 1 | 1 |" in line for line in body)


def test_rows_written_before_threads_were_recorded_say_so(rows_file, tmp_path):
    old = tmp_path / "old.json"
    old.write_text(json.dumps([{k: v for k, v in row.items() if k != "threads"}
                               for row in json.loads(rows_file.read_text())]))
    code, lines = invoke("bench-table", old, "--markdown", tmp_path / "t.md")
    assert code == 0 and "| FP32 | 1 | n/a |" in (tmp_path / "t.md").read_text(), lines


@pytest.mark.parametrize(("change", "message"), [
    ({"latency_ms_mean": "3.1"}, "row 1: latency_ms_mean = '3.1' (expected a number or null)"),
    ({"device": None}, "row 1: device = None (expected text)"),
    ({"size_mb": None}, "row 1: size_mb = None (expected a number)"),
    ({"batch": None}, "row 1: batch = None (expected a whole number >= 1)"),
    ({"threads": 2.5}, "row 1: threads = 2.5 (expected a whole number >= 1)"),
])
def test_hand_edited_rows_are_one_error_line(rows_file, tmp_path, change, message):
    edited = tmp_path / "edited.json"
    edited.write_text(json.dumps([{**row, **change} for row in json.loads(rows_file.read_text())]))
    code, lines = invoke("bench-table", edited, "--markdown", tmp_path / "t.md")
    assert code == 2 and lines == [f"error: {edited}: {message}"]


def test_model_files_in_the_wrong_place_are_one_error_line(fp32, tmp_path):
    code, lines = invoke("bench-table", fp32, "--markdown", tmp_path / "t.md")
    assert code == 2 and lines == [f"error: {fp32}: not a JSON file (not UTF-8 text; a model or an image?)"]
    code, lines = invoke("bench", fp32, *QUICK, "--torch", fp32)
    assert code == 2 and len(lines) == 1 and "PyTorch eager runs a vinetrain checkpoint (.pt)" in lines[0]
    code, lines = invoke("bench", fp32, *QUICK, "--torch", tmp_path / "missing.pt")
    assert code == 2 and lines == [f"error: --torch {tmp_path / 'missing.pt'}: checkpoint not found"]


def test_sigterm_leaves_no_temporary_folder(trained, tmp_path):
    temporary = tmp_path / "tmp"
    temporary.mkdir()
    # A checkpoint is exported into the temporary folder first; a long row keeps the run busy.
    process = subprocess.Popen([sys.executable, "-m", "vinetrain", "bench", str(trained.checkpoint), *QUICK[:-4],
                                "--energy", "none", "--threads", "1", "--min-seconds", "60"],
                               env={**os.environ, "TMPDIR": str(temporary)}, stdout=subprocess.DEVNULL,
                               stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while not any(temporary.glob("vinetrain-bench-*/*.onnx")) and time.monotonic() < deadline:
        assert process.poll() is None, process.stderr.read().decode()
        time.sleep(0.1)
    assert any(temporary.glob("vinetrain-bench-*"))
    process.send_signal(signal.SIGTERM)
    assert process.wait(timeout=60) == 128 + signal.SIGTERM
    assert not any(temporary.glob("vinetrain-bench-*"))  # (other libraries keep their own files there)
