"""`vinetrain demo --quick`: every stage runs and hands its files to the next; re-runs reuse; the report renders."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess

import pytest
import yaml
from dsfixture import real_folder
from typer.testing import CliRunner

from vinetrain.cli import app
from vinetrain.control.settings import SPCSettings
from vinetrain.core.config import to_dict
from vinetrain.core.errors import VinetrainError
from vinetrain.core.io import read_csv, read_json
from vinetrain.dataset.layout import read_manifest
from vinetrain.demo.report import data_uri
from vinetrain.demo.results import dump, load_results
from vinetrain.demo.stages import EXPORTS, DemoConfig, demo
from vinetrain.model.checkpoint import load_checkpoint

pytestmark = pytest.mark.slow

STAGES = ("synth", "annotate", "dataset", "train", "evaluate", "few_shot", "real_rows", "prune", "export", "bench",
          "control", "simulate", "layouts", "vegindex")


# The quick demo with one companion site rather than three: every stage still runs on more than one training
# site, in a fifth less time. The CLI runs below pass the same option, so that they reuse this run.
COMPANIONS = 1


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("demo")
    # With real labelled frames the real_rows stage runs too (4 frames here: fine-tuned on 2, scored on 2).
    config = DemoConfig.quick(companion_sites=COMPANIONS, real=str(real_folder(root / "real", 4)), real_frames=2)
    # The results in their JSON form: what results.json, and each stage's own files, are checked against below.
    return root / "out", dump(demo(root / "out", config)), config


def test_every_stage_leaves_its_output(demo_run):
    out, results, _ = demo_run
    for path in ("synth/grugliasco/via.json", "annotate/refined/grugliasco/report.csv", "dataset/data/manifest.csv",
                 "train/run/best.pt", "train/run/curves.png", "evaluate/metrics.json", "prune/pruned.pt",
                 "prune/pruned.report.json", *(f"export/{name}" for name in EXPORTS), "bench/rows.json",
                 "bench/table.md", "bench/plot.png", "control/table2.json", "simulate/straight_model.json",
                 "simulate/curved_oracle.png", "layouts/table.md", "vegindex/stats.csv", "few_shot/few_shot.json",
                 "few_shot/few_shot.md", "few_shot/few_shot.png", "results.json", "report.html"):
        assert (out / path).is_file(), path
    results = json.loads(json.dumps(results))
    assert read_json(out / "results.json") == results
    assert dump(load_results(out / "results.json")) == results
    for stage in STAGES:
        assert re.fullmatch("[0-9a-f]{64}", read_json(out / stage / "stage.json")["fingerprint"]), stage
    # Each stage's own files hold the figures the results show.
    assert read_json(out / "evaluate" / "metrics.json") == results["evaluate"]
    assert {**read_json(out / "few_shot" / "few_shot.json"), "settings": results["few_shot"]["settings"]} == \
        results["few_shot"]
    report = read_json(out / "prune" / "pruned.report.json")
    assert {key: results["prune"][key] for key in report} == report
    assert read_json(out / "bench" / "rows.json") == results["bench"]["rows"]
    table2 = read_json(out / "control" / "table2.json")
    assert table2 == {"settings": {**to_dict(SPCSettings()), "threshold": 0.9}, **results["control"]}
    for name, summary in results["simulate"].items():
        assert read_json(out / "simulate" / f"{name}.json") == summary
    for name, row in results["export"].items():
        assert (out / "export" / name).stat().st_size / 1e6 == pytest.approx(row["size_mb"])
    stats = read_csv(out / "vegindex" / "stats.csv")
    assert [r["image"] for r in stats] == [r["image"] for r in results["vegindex"]["rows"]] and len(stats) == 3
    best = load_checkpoint(out / "train" / "run" / "best.pt")
    assert best["arch"] == results["train"]["model"] == "paper-fine" and best["epoch"] == 1
    for png in ("train/run/curves.png", "bench/plot.png", "simulate/curved_oracle.png", "few_shot/few_shot.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", png


def test_test_site_is_held_out_with_true_masks(demo_run):
    out, _, _ = demo_run
    samples = read_manifest(out / "dataset" / "data")
    assert {s.site for s in samples if s.split == "test"} == {"baone"}
    # The named training site and its companion (a random site drawn from its name).
    assert {s.site for s in samples if s.split in ("train", "val")} == {"grugliasco", "grugliasco2"}
    assert len(samples) == 3 * 3 * 2  # 3 sites x 3 orientations x 2 frames


def test_results_hold_every_stages_figures(demo_run):
    _, results, _ = demo_run
    assert set(results["evaluate"]) >= {"iou", "pixel_accuracy", "precision_at_iou", "per_site", "per_orientation"}
    assert results["evaluate"]["n_images"] == 6
    quality = results["annotate"]
    assert 0.0 < quality["rough"] < 1.0 and 0.0 < quality["refined"] <= 1.0
    assert results["train"]["epochs"] == 1
    assert results["export"]["fp16.onnx"]["size_mb"] < 0.55 * results["export"]["fp32.onnx"]["size_mb"]
    assert {r["model"] for r in results["bench"]["rows"]} >= set(EXPORTS)
    assert set(results["control"]) == {"centre", "left", "right"}
    assert results["simulate"]["straight_oracle"]["trials"] == 1
    real = results["real_rows"]
    assert real["frames"] == 4 and real["fine_tuned"]["2"]["frames"] == ["real__row_01", "real__row_03"]
    assert real["fine_tuned"]["2"]["scored_on"] == ["real__row_00", "real__row_02"]
    assert 0.0 <= real["zero_shot"]["iou"] <= 1.0
    # Every layout x controller x world, on the network's masks and on the true ones, one trial each.
    layouts = results["layouts"]["rows"]
    assert len(layouts) == 3 * 3 * 2 * 2 and {r["trials"] for r in layouts} == {1}
    assert {(r["layout"], r["controller"], r["world"], r["masks"]) for r in layouts} == {
        (layout, controller, world, masks) for layout in ("vsp", "pergola", "orchard")
        for controller in ("spc", "segmin", "segmind") for world in ("straight", "curved")
        for masks in ("network", "true")}
    # Under a closed canopy SPC finds no free column on the true masks: it faults on every frame.
    assert all(r["fault_rate"] > 0.9 for r in layouts
               if r["controller"] == "spc" and r["layout"] != "vsp" and r["masks"] == "true")


def test_few_shot_fine_tunes_the_trained_network_on_pool_frames_and_scores_the_test_block(demo_run):
    out, results, config = demo_run
    curve = results["few_shot"]
    # 2 frames per drive: the first is the pool, the last the test block (no gap); one step per fine-tune.
    assert curve["counts"] == [2] and curve["pool"] == 3 and curve["test"] == 3 and curve["steps"] == 1
    assert curve["baseline"]["steps"] == 3 and "selection" not in curve
    runs = [curve["zero_shot"], *curve["curve"]["pretrained"].values(), *curve["curve"]["scratch"].values(),
            curve["baseline"]]
    assert len(runs) == 4 and all(0.0 <= r["iou"] <= 1.0 and 0.0 <= r["pixel_accuracy"] <= 1.0 for r in runs)
    assert curve["goal"]["target"] == round(0.95 * curve["baseline"]["iou"], 4)
    assert curve["goal"]["met"] == (curve["curve"]["pretrained"]["2"]["iou"] >= curve["goal"]["target"])
    # The fine-tune starts from the demo's network at the lower lr; from scratch, from nothing at the recipe's.
    folder = out / "few_shot"
    pretrained = yaml.safe_load((folder / "configs" / "pretrained-2.yaml").read_text())
    scratch = yaml.safe_load((folder / "configs" / "scratch-2.yaml").read_text())
    assert pretrained["pretrained"] == str(out / "train" / "run" / "best.pt") and pretrained["lr"] == 5e-4
    assert scratch["pretrained"] == "none" and scratch["lr"] == 0.002 and scratch["epochs"] == 1
    # Trained on refined pool frames, each a frame of another place than the test block's (the drives' last).
    manifest = read_csv(folder / "data" / "runs" / "pretrained-2" / "manifest.csv")
    trained = {row["id"].split("#")[0] for row in manifest if row["split"] == "train"}
    tested = {row["id"].split("#")[0] for row in manifest if row["split"] == "test"}
    assert len(trained) == 2 and len(tested) == 3 and not trained & tested
    assert all(id_.endswith("_0001") for id_ in tested) and all(id_.endswith("_0000") for id_ in trained)
    assert "Goal: 2 frames from the pretraining >= 0.95x" in (folder / "few_shot.md").read_text()
    page = (out / "report.html").read_text()
    section = page[page.index("<h2>Annotate less</h2>"):]
    assert data_uri(folder / "few_shot.png") in section and "stands in for the synthetic pretraining" in section
    assert f"all 3 pool frames (from scratch, 3 steps)</td><td></td><td>{curve['baseline']['iou']:.3f}" in section


def test_a_second_run_reuses_every_stage_and_a_change_redoes_what_depends_on_it(demo_run):
    out, _, config = demo_run
    quick = ["demo", "--out", str(out), "--quick", "--companion-sites", str(COMPANIONS), "--real", config.real,
             "--real-frames", "2"]
    result = CliRunner().invoke(app, quick)
    assert result.exit_code == 0, result.output
    assert result.output.count("reused (inputs, settings and code unchanged)") == len(STAGES)
    stamps = {stage: (out / stage / "stage.json").stat().st_mtime_ns for stage in STAGES}
    # Two trials of half the length: a changed setting at the cost of the one trial before.
    changed = CliRunner().invoke(app, [*quick, "--sim-trials", "2", "--sim-row-length", "1.5"])
    assert changed.exit_code == 0, changed.output
    assert changed.output.count("reused") == len(STAGES) - 1  # only the simulation is redone
    after = {stage: (out / stage / "stage.json").stat().st_mtime_ns for stage in STAGES}
    assert after.pop("simulate") != stamps.pop("simulate") and after == stamps  # the others were not rewritten
    assert read_json(out / "results.json")["simulate"]["straight_model"]["trials"] == 2


def test_the_report_is_self_contained(demo_run):
    out, _, _ = demo_run
    page = (out / "report.html").read_text()
    assert not re.search(r"(src|href)=[\"']https?://", page)  # nothing fetched from a network
    images = re.findall(r'<img src="data:image/png;base64,', page)
    assert len(images) >= 6
    assert "Table II" in page and "0.0767" in page
    assert "<h2>Real rows</h2>" in page and "fine-tuned on 2 real frames" in page


def _chromium() -> str | None:
    """Debian's Chromium, installed here when missing and this runs as root (as CI does)."""
    found = shutil.which("chromium") or shutil.which("chromium-browser")
    if found is None and shutil.which("apt-get") and os.geteuid() == 0:
        subprocess.run("apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium",
                       shell=True, capture_output=True, timeout=900)
        found = shutil.which("chromium")
    return found


def test_the_report_renders_in_chromium_with_every_image(demo_run, tmp_path):
    out, _, _ = demo_run
    chromium = _chromium()
    if chromium is None:
        pytest.skip("headless Chromium is not installed and could not be installed (apt-get install chromium)")
    result = subprocess.run(
        [chromium, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         f"--user-data-dir={tmp_path / 'profile'}", "--virtual-time-budget=5000", "--dump-dom",
         (out / "report.html").as_uri()], capture_output=True, text=True, timeout=120)
    match = re.search(r'data-images-loaded="(\d+)/(\d+)"', result.stdout)
    assert match, result.stdout[-500:] + result.stderr[-500:]
    loaded, total = int(match.group(1)), int(match.group(2))
    assert total >= 6 and loaded == total


@pytest.mark.parametrize(("changes", "message"), [
    ({"train_site": ["vigna"], "test_site": "vigna2"},
     "'vigna2' is one of the training sites (vigna, vigna2, vigna3, vigna4)"),
    ({"train_site": ["a", "b", "a"]}, "names a site twice"),
    ({"train_site": ["a", "", "b"]}, "empty site name"),
    ({"train_site": []}, "empty site name"),
    ({"train_site": "a,b"}, "demo: train_site: expected a list, got 'a,b'"),
    ({"companion_sites": -1}, "companion_sites"),
    ({"few_shot_counts": [10, 5]}, "counts = [10, 5]: give at least one count, each once, in increasing order"),
    ({"few_shot_counts": []}, "counts = []: give at least one count"),
    ({"realism": "foggy"}, "demo: realism = 'foggy' is not one of clean, field, photo"),
    ({"few_shot_steps": 0}, "few_shot_steps = 0 is out of range (at least 1)"),
])
def test_site_choices_are_checked(changes, message):
    with pytest.raises(VinetrainError, match=re.escape(message)):
        DemoConfig(**changes)


def test_companion_sites_follow_the_first_named_site():
    assert DemoConfig(train_site=["a", "b"], companion_sites=1).train_sites == ["a", "b", "a2"]
    assert DemoConfig(train_site=["a"], companion_sites=0).train_sites == ["a"]


@pytest.mark.parametrize("given", ["a, b", "[a, b]"])
def test_list_settings_take_a_list_or_the_older_comma_separated_text(given, tmp_path):
    from vinetrain.core.config import load_config

    config = tmp_path / "demo.yaml"
    config.write_text(f"train_site: {given}\nfew_shot_counts: '5,10'\n")
    loaded = load_config(DemoConfig, config, {"companion_sites": 0})
    assert (loaded.train_sites, loaded.few_shot_counts) == (["a", "b"], [5, 10])
    with pytest.raises(VinetrainError, match=re.escape("few_shot_counts[1]: expected an integer, got 'x'")):
        load_config(DemoConfig, None, {"few_shot_counts": "5,x"})


def test_an_unknown_last_stage_is_refused_before_anything_runs(tmp_path):
    from vinetrain.core.progress import console
    from vinetrain.demo.stages import run_stages

    with pytest.raises(VinetrainError, match="no stage 'trian'; the stages are synth, annotate"):
        run_stages(tmp_path / "out", DemoConfig.quick(), False, console, last="trian")
    assert not (tmp_path / "out").exists()
