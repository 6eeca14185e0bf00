"""The one output check (vinetrain.core.io.check_outputs) and the commands that make it before any work: nothing
of the user's is replaced or written into, and the demo replaces only its own stage folders."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest
from dsfixture import make_dataset, untrained_checkpoint
from typer.testing import CliRunner

from vinetrain.cli import app
from vinetrain.core.errors import VinetrainError
from vinetrain.core.io import check_outputs, mark_output, write_json
from vinetrain.core.progress import console
from vinetrain.demo.cache import RECORD, Stages, refuse_foreign

runner = CliRunner()


def digest(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def refused(args: list[str], message: str) -> None:
    result = runner.invoke(app, [str(arg) for arg in args])
    assert result.exit_code == 2, result.output
    assert message in " ".join(result.output.split()), result.output


# --- check_outputs ------------------------------------------------------------------------------------------------

@pytest.fixture
def place(tmp_path):
    (tmp_path / "inputs").mkdir()
    (tmp_path / "inputs" / "a.txt").write_text("input")
    (tmp_path / "old.json").write_text("{}")
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("x")
    (tmp_path / "empty").mkdir()
    return tmp_path


@pytest.mark.parametrize(("outputs", "folders", "message"), [
    ({"--json": "inputs/a.txt"}, (), "the output is the input"),
    ({"--json": "inputs/new.json"}, (), "lies inside the input folder"),
    ({"--out": "."}, ("--out",), "contains the input"),
    ({"--json": "new.json", "--plot": "new.json"}, (), "--plot new.json: the same path as --json"),
    ({"--json": "old.json"}, (), "--json old.json: exists (pass --overwrite"),
    ({"--json": "full"}, (), "--json full: is a folder"),
    ({"--out": "old.json"}, ("--out",), "--out old.json: exists and is not a folder"),
    ({"--out": "full"}, ("--out",), "--out full: folder exists and is not empty (pass --overwrite"),
    ({"--markdown": "old.json/deep/t.md"}, (), "--markdown old.json/deep/t.md: old.json is a file, not a folder"),
    ({"--markdown": "/proc/vinetrain-t.md"}, (), "--markdown /proc/vinetrain-t.md: cannot write in /proc"),
])
def test_check_outputs_refuses(place, outputs, folders, message, monkeypatch):
    monkeypatch.chdir(place)
    with pytest.raises(VinetrainError, match=message.replace("(", r"\(")):
        check_outputs(outputs, ["inputs/a.txt", "inputs", None], overwrite=False, folders=folders)


def test_check_outputs_lets_through_what_touches_nothing(place, monkeypatch):
    monkeypatch.chdir(place)
    check_outputs({"--json": "new.json", "--out": "empty", "--plot": None}, ["inputs"], overwrite=False,
                  folders=("--out",))
    mark_output("full")  # a folder a command wrote: its --overwrite may replace it
    check_outputs({"--json": "old.json", "--out": "full"}, ["inputs"], overwrite=True, folders=("--out",))
    check_outputs({"--json": "new/deeper/m.json"}, ["inputs"], overwrite=False)  # folders made on writing
    assert sorted(p.name for p in place.iterdir()) == ["empty", "full", "inputs", "old.json"]  # no probe left
    with pytest.raises(VinetrainError, match="the output is the input"):  # --overwrite never replaces an input
        check_outputs({"--json": "inputs/a.txt"}, ["inputs/a.txt"], overwrite=True)


# --- the commands, before any work --------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def files(tmp_path_factory):
    root = tmp_path_factory.mktemp("inputs")
    return root, untrained_checkpoint(root / "m.pt"), make_dataset(root / "ds", {"train": 2, "val": 1, "test": 1})


def test_export_and_prune_check_every_file_they_write(files, tmp_path):
    root, checkpoint, ds = files
    before = digest(root)
    renamed = tmp_path / "m.onnx"
    renamed.write_bytes(checkpoint.read_bytes())
    refused(["export", renamed, "-o", renamed], "the output is the input")
    (tmp_path / "e.rejected.onnx").write_bytes(b"kept from a failed export")
    refused(["export", checkpoint, "-o", tmp_path / "e.onnx"],
            "the copy kept if parity fails " f"{tmp_path / 'e.rejected.onnx'}: exists (pass --overwrite")
    (tmp_path / "p.report.json").write_text("{}")
    refused(["prune", checkpoint, "-o", tmp_path / "p.pt"], f"the report {tmp_path / 'p.report.json'}: exists")
    (tmp_path / "q.finetune").mkdir()
    (tmp_path / "q.finetune" / "last.pt").write_bytes(b"an earlier run")
    refused(["prune", checkpoint, "-o", tmp_path / "q.pt", "--data", ds, "--finetune-epochs", "1"],
            f"the fine-tuning run {tmp_path / 'q.finetune'}: folder exists and is not empty")
    refused(["prune", checkpoint, "-o", ds / "p.pt", "--data", ds], "lies inside the input folder")
    assert not {"e.onnx", "p.pt", "q.pt"} & {p.name for p in tmp_path.iterdir()}
    assert (tmp_path / "q.finetune" / "last.pt").read_bytes() == b"an earlier run"
    assert digest(root) == before


def test_train_and_the_data_commands_check_their_folders(files, tmp_path):
    root, _, ds = files
    before = digest(root)
    run = tmp_path / "run"
    run.mkdir()
    (run / "my.yaml").write_text("epochs: 1\n")
    # --overwrite would delete the config it was started with.
    refused(["train", "--data", ds, "--out", run, "--config", run / "my.yaml", "--overwrite"],
            "contains the input")
    assert (run / "my.yaml").read_text() == "epochs: 1\n"
    refused(["build-dataset", ds, "--out", root, "--overwrite"], "contains the input")
    (tmp_path / "masks").write_text("a file")
    refused(["annotate-refine", tmp_path / "via.json", "--images", ds / "images", "--out", tmp_path / "masks"],
            "exists and is not a folder")
    refused(["extract-frames", tmp_path / "v.mp4", "--out", run], "folder exists and is not empty")
    assert digest(root) == before


def test_overwrite_never_replaces_a_file_the_command_reads(files, tmp_path):
    """Issue 32, item 2: a config, recipe, replayed CSV or starting weights is an input of the output check,
    wherever the command reads it (vinetrain.core.scope), so --overwrite neither deletes nor replaces it."""
    root, checkpoint, ds = files
    site = tmp_path / "s"
    synth_args = ["synth", site, "--sites", "q", "--frames", "1", "--size", "64x48"]
    assert runner.invoke(app, [str(a) for a in synth_args]).exit_code == 0
    (site / "synth.yaml").write_text("frames: 1\n")
    project = tmp_path / "myproj"
    mark_output(project)  # an earlier job's folder, which --overwrite may replace, but not with its recipe
    (project / "recipe.yaml").write_text("epochs: 1\n")
    run = tmp_path / "trp"
    mark_output(run)
    (run / "best.pt").write_bytes(checkpoint.read_bytes())
    (run / "empty.yaml").write_text("{}\n")  # every setting its default, for any command
    (site / "empty.yaml").write_text("{}\n")
    replay = tmp_path / "c.csv"
    replay.write_text("# settings: {}\nframe\n")
    settings = tmp_path / "settings.json"
    settings.write_text("{}\n")
    before = digest(tmp_path)
    q = site / "q"
    contains, same = "the output folder contains the input", "the output is the input"
    for args, message in [
        ([*synth_args, "--config", site / "synth.yaml", "--overwrite"], contains),
        (["pretrain", "--out", project, "--recipe", project / "recipe.yaml", "--overwrite"], contains),
        (["train", "--data", ds, "--out", run, "--pretrained", run / "best.pt", "--overwrite"], contains),
        (["annotate-refine", q / "via.json", "--images", q / "images", "--out", site, "--config", site / "empty.yaml",
          "--overwrite"], contains),
        (["build-dataset", q, "--out", run, "--config", run / "empty.yaml", "--overwrite"], contains),
        (["control", "--masks", q / "masks", "--out", replay, "--config", replay, "--overwrite"], same),
        (["control-eval", "--oracle", "--data", q, "--json", settings, "--config", settings, "--overwrite"], same),
        (["simulate", "--oracle", "--json", settings, "--config", settings, "--overwrite"], same),
        (["pre-annotate", checkpoint, "--images", q / "images", "--out", settings, "--config", settings,
          "--overwrite"], same),
    ]:
        refused(args, message)
        assert digest(tmp_path) == before, args[0]


def test_overwrite_replaces_only_a_folder_of_the_command_s_own(files, tmp_path):
    """Issue 32, item 3: --overwrite replaces a folder that carries the command's marker, never one of the
    user's (no marker) nor another command's output."""
    root, checkpoint, ds = files
    site = tmp_path / "s"
    assert runner.invoke(app, ["synth", str(site), "--sites", "q", "--frames", "1", "--size", "64x48"]).exit_code == 0
    q = site / "q"
    other = tmp_path / "other"
    assert runner.invoke(app, ["synth", str(other), "--sites", "q", "--frames", "1", "--size", "64x48"]).exit_code == 0
    important = tmp_path / "important"
    important.mkdir()
    (important / "thesis.txt").write_text("two years of work")
    before = digest(tmp_path)
    for command in (["annotate-refine", q / "via.json", "--images", q / "images", "--no-refine"],
                    ["build-dataset", q], ["pretrain"], ["train", "--data", ds],
                    ["extract-frames", q / "images" / "q_centre_0000.jpg"]):
        refused([*command, "--out", important, "--overwrite"], "holds files vinetrain did not write")
        refused(["synth", important, "--sites", "q", "--overwrite"], "holds files vinetrain did not write")
    # Another command's output: a data set is not annotate-refine's to replace.
    refused(["annotate-refine", q / "via.json", "--images", q / "images", "--no-refine", "--out", other,
             "--overwrite"], "the output of `vinetrain synth`")
    assert digest(tmp_path) == before
    masks = tmp_path / "masks"
    args = ["annotate-refine", str(q / "via.json"), "--images", str(q / "images"), "--no-refine", "--out", str(masks)]
    assert runner.invoke(app, args).exit_code == 0
    (masks / "stale.png").write_bytes(b"left by the earlier run")
    result = runner.invoke(app, [*args, "--overwrite"])  # its own folder: replaced whole
    assert result.exit_code == 0, result.output
    assert not (masks / "stale.png").exists() and (masks / "report.csv").is_file()


def test_evaluate_refuses_an_earlier_result_without_overwrite(files, tmp_path):
    root, checkpoint, ds = files
    before = digest(root)
    metrics = tmp_path / "m.json"
    metrics.write_text("{}")
    refused(["evaluate", checkpoint, "--data", ds, "--json", metrics, "--device", "cpu"], f"--json {metrics}: exists")
    assert metrics.read_text() == "{}"
    refused(["evaluate", checkpoint, "--data", ds, "--json", checkpoint, "--device", "cpu"], "the output is the input")
    overlays = tmp_path / "overlays"
    overlays.mkdir()
    (overlays / "mine.png").write_bytes(b"not ours")
    refused(["evaluate", checkpoint, "--data", ds, "--out", overlays, "--device", "cpu"],
            f"--out {overlays}: folder exists and is not empty")
    result = runner.invoke(app, [str(a) for a in ["evaluate", checkpoint, "--data", ds, "--json", metrics,
                                                    "--device", "cpu", "--overwrite"]])
    assert result.exit_code == 0, result.output
    assert '"n_images": 1' in metrics.read_text().replace("\n", "")
    assert digest(root) == before


# --- the demo: only its own stage folders -------------------------------------------------------------------------

def test_the_demo_refuses_a_stage_folder_of_the_users(tmp_path):
    out = tmp_path / "d"
    (out / "export").mkdir(parents=True)
    (out / "export" / "mine.onnx").write_bytes(b"the user's model")
    for extra in ([], ["--overwrite"]):
        refused(["demo", "--quick", "--out", out, *extra],
                f"{out / 'export'}: holds files the demo did not write (no stage.json)")
    assert (out / "export" / "mine.onnx").read_bytes() == b"the user's model"
    assert sorted(p.name for p in out.iterdir()) == ["export"]  # refused before the first stage


@pytest.mark.parametrize(("name", "content", "message"), [
    ("results.json", '{"mine": 1}', "not the results of a demo"),
    ("report.html", "<html>my notes</html>", "not a demo report"),
    ("train", "a file", "exists and is not a folder"),
])
def test_the_demo_refuses_other_files_of_the_users(tmp_path, name, content, message):
    out = tmp_path / "d"
    out.mkdir()
    (out / name).write_text(content)
    refused(["demo", "--quick", "--out", out, "--overwrite"], message)
    assert (out / name).read_text() == content and sorted(p.name for p in out.iterdir()) == [name]


def test_a_failed_stage_stays_the_demos_to_redo(tmp_path):
    def fails(folder: Path) -> dict:
        (folder / "half.txt").write_text("half done")
        raise VinetrainError("no luck")

    done = {"synth": dict[str, bool]}  # the result type of the stand-in synth stage
    with pytest.raises(VinetrainError, match="demo stage 'synth' failed: no luck"):
        Stages(tmp_path, False, console, done).run("synth", {}, (), fails)
    refuse_foreign([tmp_path / "synth"])  # its stage.json says it is the demo's, though it has no result
    result = Stages(tmp_path, False, console, done).run("synth", {}, (), lambda folder: {"done": True})
    assert result == {"done": True} and not (tmp_path / "synth" / "half.txt").exists()
    write_json(tmp_path / "mine" / "notes.json", {})
    (tmp_path / "mine" / RECORD).unlink(missing_ok=True)
    with pytest.raises(VinetrainError, match="holds files the demo did not write"):
        refuse_foreign([tmp_path / "mine"])
