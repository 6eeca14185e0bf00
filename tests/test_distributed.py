
import pytest
import torch
from conftest import run_torchrun
from dsfixture import make_dataset

from vinetrain.core.io import read_csv
from vinetrain.model.checkpoint import load_checkpoint


@pytest.mark.slow
def test_torchrun_two_processes_with_gloo(tmp_path):
    ds = make_dataset(tmp_path / "ds")
    stdout = run_torchrun(["train", "--data", str(ds), "--out", str(tmp_path / "run"), "--epochs", "2",
                           "--batch-size", "4", "--pretrained", "none"], timeout=120)
    rows = read_csv(tmp_path / "run" / "metrics.csv")
    assert [r["epoch"] for r in rows] == ["1", "2"]
    checkpoint = load_checkpoint(tmp_path / "run" / "last.pt")
    assert checkpoint["epoch"] == 2 and checkpoint["config"]["batch_size"] == 4
    assert all(torch.isfinite(t).all() for t in checkpoint["model"].values() if t.is_floating_point())
    assert stdout.count("epoch 1:") == 1  # only the first process reports
