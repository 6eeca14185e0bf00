"""The real-frame variant of the few-shot curve (vinetrain.experiments.real_rows, scripts/real_rows.py): frames
chosen by position, scored on the others, IoU against an independent computation, and the corridor abscissa."""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT
from dsfixture import real_folder, untrained_checkpoint

from vinetrain.core.errors import VinetrainError
from vinetrain.core.io import read_json, read_mask, read_rgb
from vinetrain.experiments.few_shot import FewShotSettings
from vinetrain.experiments.real_rows import corridor_columns, real_rows
from vinetrain.runtime.predictor import load_model
from vinetrain.runtime.preprocess import to_network_input

FAST = dataclasses.replace(FewShotSettings(), steps=2, epoch_images=16, threads=1)


def test_corridor_of_one_mask_is_the_free_run_between_the_rows():
    mask = np.zeros((224, 224), bool)
    mask[20:120, :80] = True
    mask[20:120, 150:] = True
    assert corridor_columns(mask) == pytest.approx((80 + 149) / 2)
    assert corridor_columns(np.ones((224, 224), bool)) is None  # no corridor: a fault


@pytest.mark.slow
def test_real_rows_scores_the_frames_it_did_not_fine_tune_on(tmp_path):
    folder = real_folder(tmp_path / "real")
    model = untrained_checkpoint(tmp_path / "net.pt", model="paper-fine", size=224)
    results = real_rows(folder, tmp_path / "out", model, [2], FAST)
    run = results["fine_tuned"]["2"]
    # Spread over name order (the middle of [0, 1, 2] and of [3, 4]), never chosen by score.
    assert run["frames"] == ["real__row_01", "real__row_04"]
    assert run["scored_on"] == ["real__row_00", "real__row_02", "real__row_03"]
    # The zero-shot IoU, computed here from the predictor and the built data set's masks: the mean over frames.
    predictor = load_model(model, "cpu")
    ious = []
    for sample in sorted((tmp_path / "out" / "data" / "real" / "images").glob("*.png")):
        predicted = predictor.predict(to_network_input(read_rgb(sample), (224, 224)))[0, 0] > predictor.threshold
        truth = read_mask(sample.parent.parent / "masks" / sample.name)
        ious.append((predicted & truth).sum() / (predicted | truth).sum())
    assert results["zero_shot"]["iou"] == pytest.approx(np.mean(ious), abs=1e-4)
    assert (tmp_path / "out" / "runs" / "real-2" / "last.pt").is_file()
    assert "| fine-tuned on 2 real frames | the other 3 |" in (tmp_path / "out" / "real_rows.md").read_text()


@pytest.mark.slow
def test_the_script_refuses_counts_that_leave_no_frame_to_score(tmp_path):
    folder = real_folder(tmp_path / "real", count=3)
    model = untrained_checkpoint(tmp_path / "net.pt", model="paper-fine", size=224)
    done = subprocess.run([sys.executable, str(ROOT / "scripts" / "real_rows.py"), "--pretrained", str(model),
                           "--real", str(folder), "--out", str(tmp_path / "out"), "--counts", "3"],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 1 and "error: counts [3]: each must leave frames to score on" in done.stderr
    assert not (tmp_path / "out").exists()  # refused before anything is built


@pytest.mark.slow
def test_the_learning_rate_is_chosen_without_the_frames_it_is_scored_on(tmp_path):
    folder = real_folder(tmp_path / "real")
    model = untrained_checkpoint(tmp_path / "net.pt", model="paper-fine", size=224)
    lrs = [1e-4, 3e-2]
    run = real_rows(folder, tmp_path / "out", model, [2], FAST, lrs)["fine_tuned"]["2"]
    chosen = ["real__row_01", "real__row_04"]
    for lr, held_out in run["lr_choice"].items():
        assert set(held_out) == {"mean", *chosen}
        assert held_out["mean"] == pytest.approx(np.mean([held_out[frame] for frame in chosen]), abs=1e-4)
        for frame in chosen:
            record = read_json(tmp_path / "out" / "results" / f"real-2-lr{lr}-without-{frame}.json")
            assert record["frames"] == [other for other in chosen if other != frame] and record["lr"] == float(lr)
    assert run["lr"] == max(lrs, key=lambda lr: run["lr_choice"][f"{lr:g}"]["mean"])
    assert read_json(tmp_path / "out" / "results" / "real-2.json")["lr"] == run["lr"]
    table = (tmp_path / "out" / "real_rows.md").read_text()
    assert f"- fine-tuned on 2: lr {run['lr']:g}, chosen by leave-one-out" in table
    # Run again with one rate: the final fine-tune is redone at it, not read back from the first run's record.
    other = next(lr for lr in lrs if lr != run["lr"])
    again = real_rows(folder, tmp_path / "out", model, [2], FAST, [other])["fine_tuned"]["2"]
    assert again["lr"] == other and again["lr_choice"] == {}
    assert read_json(tmp_path / "out" / "results" / "real-2.json")["lr"] == other


def test_choosing_a_learning_rate_needs_two_frames_to_leave_one_out(tmp_path):
    folder = real_folder(tmp_path / "real", count=3)
    with pytest.raises(VinetrainError, match=r"counts \[1\]: choosing among learning rates .* at least 2"):
        real_rows(folder, tmp_path / "out", tmp_path / "absent.pt", [1], FAST, [1e-4, 1e-3])
    assert not (tmp_path / "out").exists()
