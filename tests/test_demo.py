"""`vinetrain demo` end to end, at toy size: every stage runs and hands its files to the next."""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

from vinetrain.cli import app
from vinetrain.dataset.layout import read_manifest
from vinetrain.demo import DemoConfig, demo
from vinetrain.io import read_json

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("demo")
    train_config = root / "tiny.yaml"
    train_config.write_text("model: paper\npretrained: none\nfreeze_backbone_epochs: 0\nepochs: 1\nbatch_size: 4\n"
                            "optimizer: adam\nthreads: 1\n")
    config = DemoConfig(frames=2, width=160, height=120, workers=1, train_config=train_config)
    return root / "out", demo(root / "out", config), config


def test_every_stage_leaves_its_output(demo_run):
    out, results, _ = demo_run
    for path in ("synth/grugliasco/via.json", "refined/grugliasco/report.csv", "dataset/manifest.csv",
                 "train/best.pt", "train/metrics.csv", "evaluate/metrics.json", "results.json"):
        assert (out / path).is_file(), path
    assert read_json(out / "results.json") == results


def test_test_site_is_held_out_with_true_masks(demo_run):
    out, _, _ = demo_run
    samples = read_manifest(out / "dataset")
    assert {s.site for s in samples if s.split == "test"} == {"baone"}
    assert {s.site for s in samples if s.split in ("train", "val")} == {"grugliasco"}
    assert len(samples) == 2 * 3 * 2


def test_results_hold_the_papers_metrics(demo_run):
    _, results, _ = demo_run
    assert set(results["test"]) >= {"iou", "pixel_accuracy", "precision_at_iou", "per_site", "per_orientation"}
    assert results["test"]["n_images"] == 6
    quality = results["annotation_iou"]
    assert 0.0 < quality["rough"] < 1.0 and 0.0 < quality["refined"] <= 1.0
    assert results["training"]["epochs"] == 1


def test_demo_refuses_to_overwrite_without_flag(demo_run):
    out, _, config = demo_run
    result = CliRunner().invoke(app, ["demo", "--out", str(out), "--train-config", str(config.train_config)])
    assert result.exit_code == 2
    assert "--overwrite" in result.output
