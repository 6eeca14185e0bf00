"""Every command, given bad options or bad files: one `error:` line naming what is wrong, exit status 2, no
traceback, nothing written."""

from __future__ import annotations

import shutil
import sys

import pytest
import torch
import typer
from dsfixture import make_dataset
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from onnx_models import conv_model
from typer.testing import CliRunner

from vinetrain.cli import app
from vinetrain.core.io import read_json

runner = CliRunner()


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    root = tmp_path_factory.mktemp("bad")
    (root / "notes.txt").write_text("not a model, an image or a video\n")
    (root / "empty.pt").write_bytes(b"")
    (root / "text.pt").write_text("hello")
    (root / "images").mkdir()
    (root / "images" / "frame.jpg").write_text("not a JPEG")
    (root / "via.json").write_text('{"_via_settings": {}, "_via_img_metadata": {"frame.jpg1": {"filename": '
                                   '"frame.jpg", "regions": [{"shape_attributes": {"name": "rect", "x": 1, "y": 1, '
                                   '"width": 5, "height": 5}, "region_attributes": {}}]}}}')
    (root / "broken.yaml").write_text("epochs: [1, 2\n")
    make_dataset(root / "ds", per_split={"train": 2, "val": 1, "test": 1}, size=32)
    conv_model(root / "nhwc.onnx", (1, 32, 32, 3), nhwc=True)
    conv_model(root / "two_channel.onnx", (1, 2, 32, 32))
    (root / "onnx.pt").write_bytes(conv_model(root / "fits.onnx").read_bytes())  # an ONNX file renamed .pt
    torch.save({"weights": torch.zeros(2)}, root / "torch.onnx")  # a PyTorch file renamed .onnx
    return root


# case -> (arguments, a fragment the one error line must contain, or a tuple of them of which one must be in
# it: an option checked by the option parser or by the settings' range check is worded either way). The fragment
# names the check the case is for: each input is bad in one way only, and where a later check would refuse it
# too (the text file given as a checkpoint to `evaluate --threshold 2`), the message tells which check spoke, so
# deleting a check fails its case.
CASES = {
    "synth: frames not a number": (["synth", "{out}", "--frames", "many"],
                                   ("Invalid value for '--frames': Input should be a valid integer",
                                    "frames: expected an integer")),
    "synth: negative frames": (["synth", "{out}", "--frames", "-3"], "frames = -3 is out of range (at least 1)"),
    "synth: unknown option": (["synth", "{out}", "--colour", "red"], "No such option: --colour"),
    "synth: bad config file": (["synth", "{out}", "--config", "{root}/broken.yaml"],
                               "broken.yaml: not valid YAML (line 2, column 1"),
    "extract-frames: not a video": (["extract-frames", "{root}/notes.txt", "--out", "{out}"],
                                    "notes.txt: OpenCV cannot open this video"),
    "extract-frames: a folder": (["extract-frames", "{root}/images", "--out", "{out}"],
                                 "images: a folder, not a video; give its video files"),
    "extract-frames: every 0": (["extract-frames", "{root}/notes.txt", "--out", "{out}", "--every", "0"],
                                ("Invalid value for '--every': Input should be greater than or equal to 1",
                                 "every = 0 is out of range (at least 1)")),
    "annotate-refine: missing VIA": (["annotate-refine", "{root}/none.json", "--images", "{root}/images", "--out",
                                      "{out}"], "none.json: cannot read (No such file or directory)"),
    "annotate-refine: text as JSON": (["annotate-refine", "{root}/notes.txt", "--images", "{root}/images", "--out",
                                       "{out}"], "notes.txt: not valid JSON (line 1, column 1"),
    "annotate-refine: unreadable image": (["annotate-refine", "{root}/via.json", "--images", "{root}/images",
                                           "--out", "{out}"], "frame.jpg: not a readable image"),
    "annotate-refine: 1 component": (["annotate-refine", "{root}/via.json", "--images", "{root}/images", "--out",
                                      "{out}", "--components", "1"], "components = 1 is out of range (at least 2)"),
    "build-dataset: no such source": (["build-dataset", "{root}/nowhere", "--out", "{out}"],
                                      "nowhere: no images/ folder"),
    "build-dataset: val share 2": (["build-dataset", "{root}/ds", "--out", "{out}", "--val", "2"],
                                   ("Invalid value for '--val': Input should be less than or equal to 0.99",
                                    "--val must be a share in [0, 1), got 2.0", "val = 2.0 is out of range")),
    "info: unknown model": (["info", "resnet"], "unknown model 'resnet'; choose one of paper, paper-fine, lraspp"),
    "train: empty checkpoint as weights": (["train", "--data", "{root}/ds", "--out", "{out}", "--pretrained",
                                            "{root}/empty.pt"], "empty.pt: not a PyTorch state dict: the file is "
                                                                "empty (0 bytes)"),
    "train: text file as weights": (["train", "--data", "{root}/ds", "--out", "{out}", "--pretrained",
                                     "{root}/text.pt"], "text.pt: not a PyTorch state dict: it is a text file "
                                                        "(starts with 'hello')"),
    "train: negative lr": (["train", "--data", "{root}/ds", "--out", "{out}", "--lr", "-1"],
                           "lr = -1.0 is out of range (0.0, 10.0]"),
    "train: unknown optimizer": (["train", "--data", "{root}/ds", "--out", "{out}", "--optimizer", "sgd"],
                                 "optimizer = 'sgd' is not one of rmsprop, adam"),
    "train: unknown model": (["train", "--data", "{root}/ds", "--out", "{out}", "--model", "resnet"],
                             "model = 'resnet' is not one of paper, paper-fine, lraspp"),
    "train: not a data set": (["train", "--data", "{root}/images", "--out", "{out}", "--pretrained", "none"],
                              "images: not a vinetrain data set (no manifest.csv"),
    "train: broken config": (["train", "--data", "{root}/ds", "--out", "{out}", "--config", "{root}/broken.yaml"],
                             "broken.yaml: not valid YAML (line 2, column 1"),
    "evaluate: empty checkpoint": (["evaluate", "{root}/empty.pt", "--data", "{root}/ds", "--out", "{out}"],
                                   "empty.pt: not a PyTorch checkpoint: the file is empty (0 bytes)"),
    "evaluate: text checkpoint": (["evaluate", "{root}/text.pt", "--data", "{root}/ds", "--out", "{out}"],
                                  "text.pt: not a PyTorch checkpoint: it is a text file (starts with 'hello')"),
    "evaluate: threshold 2": (["evaluate", "{root}/text.pt", "--data", "{root}/ds", "--threshold", "2", "--out",
                               "{out}"], "threshold = 2.0 is out of range (0.0, 1.0)"),
    "evaluate: unknown split": (["evaluate", "--model", "{root}/text.pt", "--data", "{root}/ds", "--split", "dev",
                                 "--out", "{out}"], "split = 'dev' is not one of train, val, test"),
    "evaluate: bad device": (["evaluate", "{root}/text.pt", "--data", "{root}/ds", "--device", "tpu", "--out",
                              "{out}"], "--device 'tpu': choose one of auto, cpu, cuda"),
    "evaluate: two-channel model": (["evaluate", "{root}/two_channel.onnx", "--data", "{root}/ds", "--out", "{out}"],
                                    "two_channel.onnx: its input 'input' is tensor(float) 1 x 2 x 32 x 32: 2 "
                                    "channels, not 3; vinetrain feeds float32 N x 3 x H x W"),
    "evaluate: PyTorch file named .onnx": (["evaluate", "{root}/torch.onnx", "--data", "{root}/ds", "--out",
                                            "{out}"], "torch.onnx: not an ONNX model: it is a PyTorch file"),
    "evaluate: ONNX file named .pt": (["evaluate", "{root}/onnx.pt", "--data", "{root}/ds", "--out", "{out}"],
                                      "onnx.pt: not a PyTorch checkpoint: it looks like an ONNX model"),
    "control: NHWC model": (["control", "--model", "{root}/nhwc.onnx", "--rgb", "{root}/images", "--out",
                             "{out}/commands.csv"], "nhwc.onnx: its input 'input' is tensor(float) 1 x 32 x 32 x 3: "
                                                    "channels last (N x H x W x C)"),
    "simulate: NHWC model": (["simulate", "--model", "{root}/nhwc.onnx", "--trials", "1", "--json",
                              "{out}/sim.json"], "nhwc.onnx: its input 'input' is tensor(float) 1 x 32 x 32 x 3: "
                                                 "channels last"),
    "ros-node: NHWC model": (["ros-node", "--model", "{root}/nhwc.onnx", "--ros", "2"],
                             "nhwc.onnx: its input 'input' is tensor(float) 1 x 32 x 32 x 3: channels last"),
    "demo: same sites": (["demo", "--out", "{out}", "--train-site", "a", "--test-site", "a"],
                         "the test site 'a' is one of the training sites (a, a2, a3, a4)"),
    "demo: missing config": (["demo", "--out", "{out}", "--train-config", "{root}/none.yaml"],
                             "none.yaml: config file not found (bundled configs:"),
}


def check_clean_failure(args, out, cli=app, result=None):
    """The one `error:` line of a refused command (exit status 2, no traceback, nothing written); `result` when
    the command was run already."""
    result = result if result is not None else runner.invoke(cli, args)
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert result.exit_code == 2, result.output
    # A SystemExit is how a command ends with a status; any other exception escaped the error policy.
    assert isinstance(result.exception, SystemExit), repr(result.exception)
    assert "Traceback" not in result.output, result.output
    assert len(lines) == 1 and lines[0].startswith("error: "), result.output
    assert not out.exists()
    return lines[0]


@pytest.mark.parametrize("case", CASES)
def test_bad_input_fails_cleanly(case, files, tmp_path):
    out = tmp_path / "out"
    template, fragment = CASES[case]
    args = [a.format(root=files, out=out) for a in template]
    line = check_clean_failure(args, out)
    fragments = (fragment,) if isinstance(fragment, str) else fragment
    assert any(f in line for f in fragments), f"{case}: expected {fragment!r} in {line!r}"


def test_the_check_refuses_a_crash_a_traceback_and_a_written_output(tmp_path):
    """The check itself: each way of failing uncleanly, with exit status 2 where a command can give it, fails it."""
    bad = typer.Typer()
    out = tmp_path / "out"

    @bad.command()
    def crash():
        raise RuntimeError("a bug")

    @bad.command()
    def traceback():
        typer.echo("error: Traceback (most recent call last):", err=True)
        raise typer.Exit(2)

    @bad.command()
    def two_lines():
        typer.echo("error: one\nerror: two", err=True)
        raise typer.Exit(2)

    @bad.command()
    def writes():
        out.mkdir()
        typer.echo("error: refused, but wrote", err=True)
        raise typer.Exit(2)

    @bad.command()
    def clean():
        typer.echo("error: refused", err=True)
        raise typer.Exit(2)

    for command in ("crash", "traceback", "two-lines", "writes"):
        with pytest.raises(AssertionError):
            check_clean_failure([command], out, bad)
        shutil.rmtree(out, ignore_errors=True)
    assert check_clean_failure(["clean"], out, bad) == "error: refused"


@settings(max_examples=25, suppress_health_check=[HealthCheck.function_scoped_fixture], deadline=None)
# Options whose valid values cost no more work than the default (a valid --frames or --size could render for
# minutes), so a value that happens to be valid is cheap to try.
@given(option=st.sampled_from(["--seed", "--curve-radius", "--side-yaw-deg", "--jpeg-quality", "--bump-amplitude-deg",
                               "--lateral-amplitude", "--heading-amplitude-deg"]),
       value=st.one_of(st.text(min_size=1, max_size=8), st.integers(-10**6, -1).map(str),
                       st.floats(allow_nan=True).map(str)))
def test_synth_refuses_any_bad_value_in_one_line(option, value, files, tmp_path):
    out = tmp_path / "out"
    field = option[2:].replace("-", "_")
    args = ["synth", str(out), "--frames", "1", "--size", "32x32", "--sites", "a", option, value]
    result = runner.invoke(app, args)
    if result.exit_code == 0:  # a value that happens to be valid: it is the one the run records
        recorded = read_json(out / "synth.json")[field]
        assert recorded == pytest.approx(float(value)), (value, recorded)
        shutil.rmtree(out)
        return
    line = check_clean_failure(args, out, result=result)
    # The line names what it refuses: the option, the setting, or (a radius too tight for the rows) in words.
    assert any(name in line for name in (option, f"{field} = ", field.replace("_", " "))), line


def test_a_figure_is_checked_before_the_work_it_comes_after(tmp_path, monkeypatch):
    """Issue 32, items 18 and 19: `simulate --plot` without matplotlib ran the whole drive and then failed, and
    `bench-table --plot` wrote its Markdown first; an output named for another format was taken as it was."""
    rows = tmp_path / "rows.json"
    rows.write_text("[]")
    table = tmp_path / "t.md"
    for args, out, fragment in [
        (["bench-table", rows, "--markdown", table, "--plot", tmp_path / "p.txt"], table, "must be a .png file"),
        (["bench-table", rows, "--markdown", tmp_path / "t.json"], tmp_path / "t.json", "must be a .md file"),
        (["bench", tmp_path / "m.onnx", "--markdown", tmp_path / "b.json"], tmp_path / "b.json", "must be a .md file"),
        (["simulate", "--oracle", "--plot", tmp_path / "p.jpg"], tmp_path / "p.jpg", "must be a .png file"),
    ]:
        assert fragment in check_clean_failure([str(a) for a in args], out)
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # as a runtime install, without the train extra
    for args, out in [(["simulate", "--oracle", "--plot", tmp_path / "p.png"], tmp_path / "p.png"),
                      (["bench-table", rows, "--markdown", table, "--plot", tmp_path / "p.png"], table)]:
        line = check_clean_failure([str(a) for a in args], out)
        assert "needs matplotlib" in line and "vinetrain[train]" in line, line
