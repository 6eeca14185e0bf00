"""The demo's typed results (vinetrain.demo.results) and docs/results.md's table generated from them."""

from __future__ import annotations

import copy
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from vinetrain.bench.run import Row
from vinetrain.core.errors import VinetrainError
from vinetrain.core.io import read_json
from vinetrain.demo.page import table
from vinetrain.demo.results import dump, load_results

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "docs" / "demo_results.json"  # the results.json of a full `make demo`
SCRIPT = ROOT / "scripts" / "results_page.py"


@pytest.fixture
def data() -> dict:
    return copy.deepcopy(read_json(RESULTS))


def test_a_demos_results_file_reads_into_its_types_and_writes_back_key_for_key(data):
    results = load_results(RESULTS)
    assert dump(results) == data
    assert isinstance(results.bench.rows[0], Row) and results.bench.rows[0].model == data["bench"]["rows"][0]["model"]
    assert results.prune.after.macs == data["prune"]["after"]["macs"]
    assert results.simulate["curved_model"].paper_mae_m == 0.1947 and results.real_rows is None


def test_a_key_a_stage_writes_only_sometimes_is_left_out_when_absent_and_others_are_required(data):
    del data["train"]["model"]  # as an older vinetrain's train stage has it
    results = load_results(data)
    assert results.train.model is None and "model" not in dump(results)["train"]
    data["simulate"]["straight_model"]["mae_std_m"] = None  # from one seed: written as null, and kept so
    assert dump(load_results(data))["simulate"]["straight_model"]["mae_std_m"] is None
    data["evaluate"]["extra"] = 1
    with pytest.raises(VinetrainError, match=r"results\.evaluate: not the Metrics this vinetrain writes; unknown "
                                             r"extra$"):
        load_results(data)
    del data["evaluate"]["extra"], data["control"]["left"]["fault_rate"]
    with pytest.raises(VinetrainError, match=r"results\.control\.left: .* lacks fault_rate"):
        load_results(data)
    data["control"]["left"]["fault_rate"], data["layouts"]["rows"] = 0.0, {"not": "a list"}
    with pytest.raises(VinetrainError, match=r"results\.layouts\.rows: expected a list"):
        load_results(data)
    del data["control"]
    with pytest.raises(VinetrainError, match="lacks control"):
        load_results(data)


def _row(text: str, figure: str) -> list[str]:
    line = next(line for line in text.splitlines() if line.startswith(f"| {figure}"))
    return [cell.strip() for cell in line.strip("|").split("|")]


def test_the_table_shows_each_results_files_figures_beside_the_papers(data):
    data["evaluate"].update(iou=0.5, pixel_accuracy=0.25,
                            precision_at_iou={"0.4": 1.0, "0.5": 0.75, "0.6": 0.5, "0.7": 0.0})
    data["prune"]["before"]["macs"], data["prune"]["after"]["macs"] = 200, 50
    data["control"]["centre"].update(abscissa_mean=None, w_z_mean=None, fault_rate=1.0)
    data["simulate"]["curved_oracle"]["completed"] = 7
    clean = copy.deepcopy(data)
    clean["evaluate"]["iou"] = 0.75
    text = table([("ours", load_results(data)), ("clean", load_results(clean))])
    assert text.splitlines()[0] == "| figure (unseen site `baone`) | ours | clean | paper, real vineyards |"
    assert _row(text, "IoU") == ["IoU (mean over images, threshold 0.9)", "0.500", "0.750", "0.62"]
    assert _row(text, "pixel accuracy")[1:] == ["25%", "25%", "92.7%"]
    assert _row(text, "precision")[1] == "100 / 75 / 50 / 0%"
    assert _row(text, "precision")[3] == "96.8 / 85.8 / 62.8 / 24%"
    assert _row(text, "structured pruning")[1] == "ratio 0.3 + 3 epochs: 0.25x, 0.904"
    assert _row(text, "Table II abscissa")[1] == "n/a / 40.6 / 182.9"
    assert _row(text, "Table II w_z")[1] == "n/a / +0.407 / -0.402"
    assert _row(text, "Table II fault rate")[1:] == ["100 / 0 / 0%", "100 / 0 / 0%", "0 / 0.04 / 0.26%"]
    # 10 trials of each of the four runs (two worlds, network and true masks), 3 of them not completed.
    assert _row(text, "closed loop")[1].endswith("m over 10 seeds (true masks: 0.066 +- 0.033 / 0.089 +- 0.007), "
                                                  "37/40 completed")
    assert _row(text, "few-shot")[1] == ("as is 0.908; 5 / 10 / 20 frames: 0.904 / 0.912 / 0.910; from scratch "
                                         "(50 steps): 0.705 / 0.757 / 0.786; scratch on all 84 pool frames "
                                         "(150 steps): 0.868")


def _script(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True, timeout=120)


def test_the_pages_generated_table_is_what_its_results_file_gives():
    done = _script("--check")
    assert done.returncode == 0, done.stderr + "\n(run `python scripts/results_page.py`)"


def test_a_stale_table_is_found_and_rewritten_and_the_rest_of_the_page_kept(tmp_path):
    page = tmp_path / "results.md"
    shutil.copyfile(ROOT / "docs" / "results.md", page)
    original = page.read_text()
    page.write_text(re.sub(r"\| IoU \(mean over images, threshold 0\.9\) \| [0-9.]+ \|",
                           "| IoU (mean over images, threshold 0.9) | 0.999 |", original, count=1))
    assert page.read_text() != original
    stale = _script("--check", "--page", str(page))
    assert stale.returncode == 1 and "out of date" in stale.stderr
    assert _script("--page", str(page)).returncode == 0 and page.read_text() == original


def test_a_page_without_the_generated_block_is_refused(tmp_path):
    page = tmp_path / "results.md"
    page.write_text("# Results\n\nno block here\n")
    done = _script("--page", str(page), "docs/demo_results.json")
    assert done.returncode == 2 and "no generated block" in done.stderr
    assert page.read_text() == "# Results\n\nno block here\n"
