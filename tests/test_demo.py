"""`vinetrain demo --quick`: every stage runs and hands its files to the next; re-runs reuse; the report renders."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess

import pytest
from typer.testing import CliRunner

from vinetrain.cli import app
from vinetrain.core.errors import VinetrainError
from vinetrain.core.io import read_json
from vinetrain.dataset.layout import read_manifest
from vinetrain.demo.stages import EXPORTS, DemoConfig, demo

pytestmark = pytest.mark.slow

STAGES = ("synth", "annotate", "dataset", "train", "evaluate", "prune", "export", "bench", "control", "simulate",
          "vegindex")


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("demo")
    config = DemoConfig.quick()
    return root / "out", demo(root / "out", config), config


def test_every_stage_leaves_its_output(demo_run):
    out, results, _ = demo_run
    for path in ("synth/grugliasco/via.json", "annotate/refined/grugliasco/report.csv", "dataset/data/manifest.csv",
                 "train/run/best.pt", "train/run/curves.png", "evaluate/metrics.json", "prune/pruned.pt",
                 "prune/pruned.report.json", *(f"export/{name}" for name in EXPORTS), "bench/rows.json",
                 "bench/table.md", "bench/plot.png", "control/table2.json", "simulate/straight_model.json",
                 "simulate/curved_oracle.png", "vegindex/stats.csv", "results.json", "report.html"):
        assert (out / path).is_file(), path
    assert read_json(out / "results.json") == json.loads(json.dumps(results))
    for stage in STAGES:
        assert read_json(out / stage / "stage.json")["fingerprint"]


def test_test_site_is_held_out_with_true_masks(demo_run):
    out, _, _ = demo_run
    samples = read_manifest(out / "dataset" / "data")
    assert {s.site for s in samples if s.split == "test"} == {"baone"}
    # The named training site and its three companions (random sites drawn from its name).
    assert {s.site for s in samples if s.split in ("train", "val")} == {
        "grugliasco", "grugliasco2", "grugliasco3", "grugliasco4"}
    assert len(samples) == 5 * 3 * 2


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


def test_a_second_run_reuses_every_stage_and_a_change_redoes_what_depends_on_it(demo_run):
    out, _, config = demo_run
    result = CliRunner().invoke(app, ["demo", "--out", str(out), "--quick"])
    assert result.exit_code == 0, result.output
    assert result.output.count("reused (inputs and settings unchanged)") == len(STAGES)
    stamp = (out / "simulate" / "stage.json").stat().st_mtime_ns
    changed = CliRunner().invoke(app, ["demo", "--out", str(out), "--quick", "--sim-trials", "2"])
    assert changed.exit_code == 0, changed.output
    assert changed.output.count("reused") == len(STAGES) - 1  # only the simulation is redone
    assert (out / "simulate" / "stage.json").stat().st_mtime_ns != stamp
    assert read_json(out / "results.json")["simulate"]["straight_model"]["trials"] == 2


def test_the_report_is_self_contained(demo_run):
    out, _, _ = demo_run
    page = (out / "report.html").read_text()
    assert not re.search(r"(src|href)=[\"']https?://", page)  # nothing fetched from a network
    images = re.findall(r'<img src="data:image/png;base64,', page)
    assert len(images) >= 6
    assert "Table II" in page and "0.0767" in page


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
    ({"train_site": "vigna", "test_site": "vigna2"},
     "'vigna2' is one of the training sites (vigna, vigna2, vigna3, vigna4)"),
    ({"train_site": "a,b,a"}, "names a site twice"),
    ({"train_site": "a,,b"}, "empty site name"),
    ({"companion_sites": -1}, "companion_sites"),
])
def test_site_choices_are_checked(changes, message):
    with pytest.raises(VinetrainError, match=re.escape(message)):
        DemoConfig(**changes)


def test_companion_sites_follow_the_first_named_site():
    assert DemoConfig(train_site="a,b", companion_sites=1).train_sites == ["a", "b", "a2"]
    assert DemoConfig(train_site="a", companion_sites=0).train_sites == ["a"]


def test_an_unknown_last_stage_is_refused_before_anything_runs(tmp_path):
    from vinetrain.core.progress import console
    from vinetrain.demo.stages import run_stages

    with pytest.raises(VinetrainError, match="no stage 'trian'; the stages are synth, annotate"):
        run_stages(tmp_path / "out", DemoConfig.quick(), False, console, last="trian")
    assert not (tmp_path / "out").exists()
