"""The options every command spells alike (issue 33): `--model` on every command, with the old positional model
still taken; `--device` and `--overwrite` as one RunOptions; a stage's settings given whole, from --config too."""

from __future__ import annotations

import math

import numpy as np
import pytest
from onnx_models import conv_model
from typer.testing import CliRunner
from via_files import via2_json

from vinetrain.annotations.settings import AnnotateSettings
from vinetrain.cli import app
from vinetrain.core.config import SettingsInput, load_config
from vinetrain.core.errors import VinetrainError
from vinetrain.core.io import read_csv, write_json, write_rgb
from vinetrain.core.run import RunOptions
from vinetrain.frames.settings import ExtractSettings
from vinetrain.runtime.predictor import ModelSpec, load_model
from vinetrain.train.config import TrainConfig, resolve_config

runner = CliRunner()


def invoke(*args):
    return runner.invoke(app, [str(a) for a in args])


@pytest.fixture
def frames(tmp_path):
    """Three frames: a bright band on the left third, the conv model's canopy at threshold 0.8."""
    folder = tmp_path / "frames"
    for i in range(3):
        rgb = np.full((32, 32, 3), 20, np.uint8)
        rgb[:, : 10 + i] = 240
        write_rgb(folder / f"f{i}.png", rgb)
    return folder


def test_predict_takes_the_model_as_option_or_as_its_old_first_argument(tmp_path, frames):
    model = conv_model(tmp_path / "m.onnx")
    common = [frames, "--threshold", 0.8, "--device", "cpu"]
    assert invoke("predict", "--model", model, *common, "--out", tmp_path / "a").exit_code == 0
    old = invoke("predict", model, *common, "--out", tmp_path / "b")
    assert old.exit_code == 0, old.output
    # 10, 11 and 12 bright columns of 32: the same masks by either spelling
    shares = [float(row["canopy_share"]) for row in read_csv(tmp_path / "a" / "predict.csv")]
    assert shares == pytest.approx([10 / 32, 11 / 32, 12 / 32], abs=1e-4)
    assert read_csv(tmp_path / "a" / "predict.csv") == read_csv(tmp_path / "b" / "predict.csv")


@pytest.mark.parametrize("args, message", [
    (["evaluate", "--data", "ds"], "--model: a model (a checkpoint or an ONNX file) is required"),
    (["evaluate", "x.onnx", "--model", "y.onnx", "--data", "ds"], "--model y.onnx and the positional x.onnx"),
    (["pre-annotate", "--images", "i", "--out", "o.json"], "--model: a model"),
    (["export", "--out", "m.onnx"], "--model: a model"),
    (["predict", "--model", "m.onnx", "--out", "p"], "missing argument SOURCE"),
    (["synth", "--frames", "1"], "--out: an output folder is required"),
])
def test_a_missing_or_twice_given_model_is_one_error_line(tmp_path, monkeypatch, args, message):
    monkeypatch.chdir(tmp_path)
    done = invoke(*args)
    assert done.exit_code == 2 and f"error: {message}" in done.output, done.output
    assert list(tmp_path.iterdir()) == []


MODEL_COMMANDS = ("vegindex", "control", "control-eval", "simulate", "predict", "evaluate", "pre-annotate", "prune",
                  "export", "ros-node")


def test_shared_options_read_alike_on_every_command():
    """One declaration each: the same help wherever the option is (--model: the same up to what the command does
    with the model; `train --model` is the architecture, a training setting, as before)."""
    from typer.main import get_command

    commands = get_command(app).commands

    def helps(flag, names):
        return {param.help for name in names for param in commands[name].params if flag in param.opts}

    assert len(helps("--overwrite", commands)) == 1
    assert len(helps("--device", ["evaluate", "predict", "vegindex", "control", "train", "pre-annotate"])) == 1
    for name in MODEL_COMMANDS:
        (text,) = helps("--model", [name])
        assert text.startswith("Checkpoint (.pt from `vinetrain train`) or ONNX file"), name


def test_annotate_refines_workers_and_labels_come_from_a_config_file(tmp_path):
    """Before issue 33 `--config` could not set annotate-refine's workers: seven options lay outside its settings."""
    config = tmp_path / "annotate.yaml"
    config.write_text("workers: 2\nlabels: [type=vine]\nrefine: false\nline_width: 4\n")
    chosen = load_config(AnnotateSettings, config)
    assert (chosen.workers, chosen.labels, chosen.refine, chosen.line_width) == (2, ["type=vine"], False, 4.0)
    assert chosen.components == 5  # the mixture's settings are the same object's
    images = tmp_path / "img"
    write_rgb(images / "a.png", np.zeros((20, 40, 3), np.uint8))
    write_json(tmp_path / "v.json", via2_json({"a.png": [(("rect", 0, 0, 10, 5), {"type": "vine"}),
                                                         (("rect", 20, 0, 10, 10), {"type": "grass"})]}))
    done = invoke("annotate-refine", tmp_path / "v.json", "--images", images, "--out", tmp_path / "out",
                  "--config", config)
    assert done.exit_code == 0, done.output
    assert read_csv(tmp_path / "out" / "report.csv")[0]["rough_px"] == "50"  # the vine rectangle alone
    # --label, repeated as before, replaces the file's list
    done = invoke("annotate-refine", tmp_path / "v.json", "--images", images, "--out", tmp_path / "both",
                  "--config", config, "--label", "type=vine", "--label", "type=grass")
    assert done.exit_code == 0, done.output
    assert read_csv(tmp_path / "both" / "report.csv")[0]["rough_px"] == "150"


@pytest.mark.parametrize("changes, message", [
    ({"workers": -1}, "workers = -1 is out of range"),
    ({"line_width": 0.0}, "line_width = 0.0 is out of range"),
    ({"point_radius": -2.0}, "point_radius = -2.0 is out of range"),
    ({"labels": ["grass"]}, "expected KEY=VALUE"),
])
def test_annotate_settings_are_checked_when_made(changes, message):
    with pytest.raises(VinetrainError, match=message):
        AnnotateSettings(**changes)


@pytest.mark.parametrize("changes, message", [
    ({"every": 0}, r"every = 0 is out of range \(at least 1\)"),
    ({"max_skew_ms": math.nan}, "max_skew_ms = nan is out of range"),
    ({"max_skew_ms": math.inf}, "max_skew_ms = inf is out of range"),
    ({"format": "gif"}, "format = 'gif' is not one of jpg, png"),
])
def test_extract_settings_are_checked_once_when_made(changes, message):
    with pytest.raises(VinetrainError, match=message):
        ExtractSettings(**changes)


def test_run_options_and_model_spec_refuse_bad_values_when_made(tmp_path):
    with pytest.raises(VinetrainError, match="--device 'gpu'"):
        RunOptions("gpu")
    with pytest.raises(VinetrainError, match="--threads 0"):
        ModelSpec(tmp_path / "m.onnx", threads=0)
    with pytest.raises(VinetrainError, match="--runtime openvino runs on the CPU"):
        ModelSpec(tmp_path / "m.onnx", "cuda", "openvino")
    model = conv_model(tmp_path / "m.onnx")
    batch = np.random.default_rng(0).random((1, 3, 32, 32), dtype=np.float32)
    # 1 x 1 convolution of weight 0.5 per channel, then the sigmoid: computed here independently
    expected = 1 / (1 + np.exp(-0.5 * batch.sum(axis=1, keepdims=True)))
    by_spec = load_model(ModelSpec(model, "cpu", threads=1)).predict(batch)
    assert np.allclose(by_spec, expected, atol=1e-6)
    assert np.array_equal(by_spec, load_model(model, "cpu", threads=1).predict(batch))


def test_train_settings_as_an_object_or_as_what_a_command_was_given(tmp_path):
    """`train` takes its TrainConfig; a SettingsInput (a config file and the command line's values) is built by the
    stage, on the resumed run's own config when resuming."""
    config = tmp_path / "t.yaml"
    config.write_text("epochs: 3\nlr: 0.01\n")
    given = SettingsInput(TrainConfig, str(config), {"epochs": 7})
    built, checkpoint = resolve_config(given, None)
    assert (built.epochs, built.lr, checkpoint) == (7, 0.01, None)
    assert resolve_config(None, None)[0] == TrainConfig()
    with pytest.raises(VinetrainError, match="--config with --resume"):
        resolve_config(given, tmp_path / "run")
    with pytest.raises(VinetrainError, match="a resumed run keeps its own config"):
        resolve_config(TrainConfig(), tmp_path / "run")
