"""The runtime as a robot installs it: `pip install vinetrain` without extras brings no torch, and the commands
that run an ONNX model work there (predict, control, control-eval, bench, evaluate, vegindex, ros-node), on Python 3.11
and on Python 3.10 (ROS 2 Humble's), giving the same figures as the full install; a command of the training side
names the extra to install.

The wheel's dependencies come from the package index (as on a robot), so these tests need it; they skip with a
message where pip cannot reach it.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest

from vinetrain.control.run.sequence import control
from vinetrain.control.run.table2 import control_eval
from vinetrain.core.io import read_csv, read_json
from vinetrain.core.run import RunOptions
from vinetrain.evaluate import evaluate
from vinetrain.export.exporter import export
from vinetrain.predict import predict
from vinetrain.synth import SynthConfig, synth
from vinetrain.vegindex import vegindex

pytestmark = pytest.mark.slow

PYTHON_310 = ("/root/.pyenv/versions/3.10.13/bin/python3.10", "python3.10")


def runtime_env(python: str, wheel: Path, folder: Path) -> Path:
    """A fresh venv of `python` with the wheel installed as `pip install vinetrain` does: no extras."""
    subprocess.run([python, "-m", "venv", str(folder)], check=True, capture_output=True, timeout=300)
    installed = subprocess.run([str(folder / "bin" / "python"), "-m", "pip", "install", "-q", str(wheel)],
                               capture_output=True, text=True, timeout=900)
    if installed.returncode != 0:
        pytest.skip(f"pip could not install the runtime's dependencies from the package index: "
                    f"{installed.stderr.strip().splitlines()[-1:]}")
    return folder


@pytest.fixture(scope="module")
def runtime(wheel, tmp_path_factory) -> Path:
    return runtime_env(shutil.which("python3.11") or "python3", wheel, tmp_path_factory.mktemp("runtime") / "env")


@pytest.fixture(scope="module")
def drive(trained, tmp_path_factory):
    """An exported model (the shared trained network, 64 x 64) and one synthetic site to drive it on."""
    root = tmp_path_factory.mktemp("drive")
    model = export(trained.checkpoint, root / "model.onnx").path
    synth(root / "synth", SynthConfig(sites=["baone"], frames=3, width=160, height=120, seed=2))
    return model, root / "synth" / "baone"


def works(python: str) -> bool:
    """Whether `python` runs (a pyenv shim of a version not selected here does not)."""
    return subprocess.run([python, "--version"], capture_output=True).returncode == 0


def run(env: Path, *args: str, cwd: Path) -> subprocess.CompletedProcess:
    done = subprocess.run([str(env / "bin" / "vinetrain"), *args], cwd=cwd, capture_output=True, text=True,
                          timeout=600, env={**os.environ, "PYTHONPATH": "", "VINETRAIN_PROGRESS": "0"})
    assert "Traceback" not in done.stderr, done.stderr[-3000:]
    return done


def test_the_runtime_has_no_torch_and_runs_an_onnx_model(runtime, drive, trained, tmp_path):
    model, site = drive
    python = runtime / "bin" / "python"
    for module in ("torch", "torchvision", "sklearn", "onnx", "matplotlib"):
        probe = subprocess.run([str(python), "-c", f"import {module}"], capture_output=True, text=True)
        assert probe.returncode != 0 and "ModuleNotFoundError" in probe.stderr, module

    # control: the same commands as the full install's, to the byte, with the settings recorded.
    done = run(runtime, "control", "--model", str(model), "--rgb", str(site / "images"), "--depth",
               str(site / "depth"), "--out", "c.csv", "--v-max", "0.5", "--device", "cpu", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    here = tmp_path / "here.csv"
    control(here, model=model, rgb=site / "images", depth=site / "depth",
            settings=json_settings(tmp_path / "c.csv"), run=RunOptions("cpu"))
    assert (tmp_path / "c.csv").read_bytes() == here.read_bytes()
    assert all(float(row["v_x"]) <= 0.5 for row in read_csv(here))

    done = run(runtime, "control-eval", "--model", str(model), "--data", str(site), "--json", "t2.json",
               "--device", "cpu", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert read_json(tmp_path / "t2.json") == {"settings": read_json(tmp_path / "t2.json")["settings"],
                                              **control_eval(model, site, run=RunOptions("cpu"))}

    done = run(runtime, "evaluate", str(model), "--data", str(trained.ds), "--json", "m.json", "--device", "cpu",
               cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    full = evaluate(model, trained.ds, run=RunOptions("cpu"), json_path=tmp_path / "full" / "m.json").metrics
    assert read_json(tmp_path / "m.json") == full

    done = run(runtime, "vegindex", "--model", str(model), "--images", str(site / "images"), "--out", "veg",
               "--device", "cpu", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    vegindex(model, site / "images", tmp_path / "veg-full", run=RunOptions("cpu"))
    assert read_csv(tmp_path / "veg" / "stats.csv") == read_csv(tmp_path / "veg-full" / "stats.csv")

    done = run(runtime, "predict", str(model), str(site / "images"), "--out", "pred", "--video", "pred.mp4",
               "--device", "cpu", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    predict(model, site / "images", tmp_path / "pred-full", run=RunOptions("cpu"))
    assert read_csv(tmp_path / "pred" / "predict.csv") == read_csv(tmp_path / "pred-full" / "predict.csv")
    assert (tmp_path / "pred.mp4").stat().st_size > 0

    done = run(runtime, "bench", str(model), "--runs", "5", "--warmup", "1", "--min-seconds", "0", "--threads", "1",
               "--json", "bench.json", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    rows = read_json(tmp_path / "bench.json")
    assert any(row["latency_ms_mean"] is not None and row["latency_ms_mean"] > 0 for row in rows)

    done = run(runtime, "ros-node", "--help", cwd=tmp_path)
    assert done.returncode == 0 and "--model" in done.stdout


def json_settings(csv_path: Path):
    """The ControlSettings a control CSV recorded (its first line)."""
    from vinetrain.control.settings import ControlSettings
    from vinetrain.core.config import load_config

    return load_config(ControlSettings, csv_path)


def test_the_training_side_names_its_extra(runtime, trained, tmp_path):
    for args in (["train", "--data", str(trained.ds), "--out", "run"], ["info", "paper"],
                 ["evaluate", str(trained.checkpoint), "--data", str(trained.ds), "--json", "m.json"]):
        done = run(runtime, *args, cwd=tmp_path)
        assert done.returncode == 2, (args, done.stderr)
        assert done.stderr.strip().splitlines() == [
            "error: this command needs torch, which is not installed: it comes with the training side, "
            "`pip install 'vinetrain[train]'` (a runtime install runs ONNX models only)"], args


def test_the_runtime_runs_on_python_310(wheel, drive, tmp_path_factory, tmp_path):
    python = next((found for name in PYTHON_310 if (found := shutil.which(name)) and works(found)), None)
    if python is None:
        pytest.skip("no Python 3.10 here (looked for python3.10 and pyenv's 3.10.13)")
    env = runtime_env(python, wheel, tmp_path_factory.mktemp("py310") / "env")
    version = subprocess.run([str(env / "bin" / "python"), "-c", "import sys; print(sys.version_info[:2])"],
                             capture_output=True, text=True, check=True).stdout
    assert version.strip() == "(3, 10)"
    model, site = drive
    done = run(env, "control", "--model", str(model), "--rgb", str(site / "images"), "--depth", str(site / "depth"),
               "--out", "c.csv", "--device", "cpu", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    control(tmp_path / "here.csv", model=model, rgb=site / "images", depth=site / "depth", run=RunOptions("cpu"))
    assert (tmp_path / "c.csv").read_bytes() == (tmp_path / "here.csv").read_bytes()
    assert json.loads((tmp_path / "c.csv").read_text().splitlines()[0].removeprefix("# settings: "))["v_max"] == 1.0
