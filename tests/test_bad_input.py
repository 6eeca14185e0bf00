"""Every command, given bad options or bad files: one `error:` line, a non-zero exit, no traceback, nothing written."""

from __future__ import annotations

import pytest
from dsfixture import make_dataset
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from vinetrain.cli import app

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
    return root


CASES = {
    "synth: frames not a number": ["synth", "{out}", "--frames", "many"],
    "synth: negative frames": ["synth", "{out}", "--frames", "-3"],
    "synth: unknown option": ["synth", "{out}", "--colour", "red"],
    "synth: bad config file": ["synth", "{out}", "--config", "{root}/broken.yaml"],
    "extract-frames: not a video": ["extract-frames", "{root}/notes.txt", "--out", "{out}"],
    "extract-frames: every 0": ["extract-frames", "{root}/notes.txt", "--out", "{out}", "--every", "0"],
    "annotate-refine: missing VIA": ["annotate-refine", "{root}/none.json", "--images", "{root}/images", "--out",
                                     "{out}"],
    "annotate-refine: text as JSON": ["annotate-refine", "{root}/notes.txt", "--images", "{root}/images", "--out",
                                      "{out}"],
    "annotate-refine: unreadable image": ["annotate-refine", "{root}/via.json", "--images", "{root}/images",
                                          "--out", "{out}"],
    "annotate-refine: 1 component": ["annotate-refine", "{root}/via.json", "--images", "{root}/images", "--out",
                                     "{out}", "--components", "1"],
    "build-dataset: no such source": ["build-dataset", "{root}/nowhere", "--out", "{out}"],
    "build-dataset: val share 2": ["build-dataset", "{root}/ds", "--out", "{out}", "--val", "2"],
    "info: unknown model": ["info", "resnet"],
    "train: empty checkpoint as weights": ["train", "--data", "{root}/ds", "--out", "{out}", "--pretrained",
                                           "{root}/empty.pt"],
    "train: text file as weights": ["train", "--data", "{root}/ds", "--out", "{out}", "--pretrained",
                                    "{root}/text.pt"],
    "train: negative lr": ["train", "--data", "{root}/ds", "--out", "{out}", "--lr", "-1"],
    "train: unknown optimizer": ["train", "--data", "{root}/ds", "--out", "{out}", "--optimizer", "sgd"],
    "train: not a data set": ["train", "--data", "{root}/images", "--out", "{out}", "--pretrained", "none"],
    "train: broken config": ["train", "--data", "{root}/ds", "--out", "{out}", "--config", "{root}/broken.yaml"],
    "evaluate: empty checkpoint": ["evaluate", "{root}/empty.pt", "--data", "{root}/ds", "--out", "{out}"],
    "evaluate: text checkpoint": ["evaluate", "{root}/text.pt", "--data", "{root}/ds", "--out", "{out}"],
    "evaluate: threshold 2": ["evaluate", "{root}/text.pt", "--data", "{root}/ds", "--threshold", "2", "--out",
                              "{out}"],
    "evaluate: bad device": ["evaluate", "{root}/text.pt", "--data", "{root}/ds", "--device", "tpu", "--out",
                             "{out}"],
    "demo: same sites": ["demo", "--out", "{out}", "--train-site", "a", "--test-site", "a"],
    "demo: missing config": ["demo", "--out", "{out}", "--train-config", "{root}/none.yaml"],
}


def check_clean_failure(args, out):
    result = runner.invoke(app, args)
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert result.exit_code != 0, result.output
    assert "Traceback" not in result.output and result.exception is None or isinstance(result.exception,
                                                                                         SystemExit)
    assert len(lines) == 1 and lines[0].startswith("error: "), result.output
    assert not out.exists()
    return lines[0]


@pytest.mark.parametrize("case", CASES)
def test_bad_input_fails_cleanly(case, files, tmp_path):
    out = tmp_path / "out"
    args = [a.format(root=files, out=out) for a in CASES[case]]
    check_clean_failure(args, out)


@settings(max_examples=25, suppress_health_check=[HealthCheck.function_scoped_fixture], deadline=None)
# Options whose valid values cost no more work than the default (a valid --frames or --size could render for
# minutes), so a value that happens to be valid is cheap to try.
@given(option=st.sampled_from(["--seed", "--curve-radius", "--side-yaw-deg", "--jpeg-quality", "--bump-amplitude-deg",
                               "--lateral-amplitude", "--heading-amplitude-deg"]),
       value=st.one_of(st.text(min_size=1, max_size=8), st.integers(-10**6, -1).map(str),
                       st.floats(allow_nan=True).map(str)))
def test_synth_refuses_any_bad_value_in_one_line(option, value, files, tmp_path):
    out = tmp_path / "out"
    args = ["synth", str(out), "--frames", "1", "--size", "32x32", option, value]
    result = runner.invoke(app, args)
    if result.exit_code == 0:  # a value that happens to be valid: nothing to check but that it worked
        assert out.is_dir()
        import shutil

        shutil.rmtree(out)
        return
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), result.output
    assert not out.exists()
