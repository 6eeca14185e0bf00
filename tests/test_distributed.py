import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from dsfixture import make_dataset

from vinetrain.core.io import read_csv
from vinetrain.model.checkpoint import load_checkpoint


@pytest.mark.slow
def test_torchrun_two_processes_with_gloo(tmp_path):
    ds = make_dataset(tmp_path / "ds")
    torchrun = shutil.which("torchrun", path=str(Path(sys.executable).parent)) or "torchrun"
    env = {**os.environ, "VINETRAIN_PROGRESS": "0", "OMP_NUM_THREADS": "1"}
    command = [torchrun, "--standalone", "--nproc_per_node", "2", "-m", "vinetrain", "train",
               "--data", str(ds), "--out", str(tmp_path / "run"), "--epochs", "2", "--batch-size", "4",
               "--pretrained", "none", "--device", "cpu"]
    # Own process group, so that a hang kills the workers too, not only torchrun.
    process = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               start_new_session=True)
    try:
        stdout, stderr = process.communicate(timeout=120)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        stdout, stderr = process.communicate()
        pytest.fail(f"torchrun did not finish in 120 s:\n{stdout}\n{stderr}")
    assert process.returncode == 0, stdout + stderr
    rows = read_csv(tmp_path / "run" / "metrics.csv")
    assert [r["epoch"] for r in rows] == ["1", "2"]
    checkpoint = load_checkpoint(tmp_path / "run" / "last.pt")
    assert checkpoint["epoch"] == 2 and checkpoint["config"]["batch_size"] == 4
    assert all(torch.isfinite(t).all() for t in checkpoint["model"].values() if t.is_floating_point())
    assert stdout.count("epoch 1:") == 1  # only the first process reports
