"""The run folder of a training job, written as training goes:

    RUN/config.yaml   the resolved TrainConfig
    RUN/last.pt       everything needed to resume, after every epoch (and on Ctrl-C)
    RUN/best.pt       weights of the epoch with the lowest validation loss
    RUN/metrics.csv   one row per epoch
    RUN/curves.png    loss and validation IoU per epoch
"""

from __future__ import annotations

import shutil
from pathlib import Path

from vinetrain.core.config import dump_yaml
from vinetrain.core.errors import VinetrainError
from vinetrain.core.io import MARKER, atomic_write_text, is_nonempty_dir, mark_output, refuse_foreign
from vinetrain.train.config import TrainConfig

RUN_FILES = ("config.yaml", "metrics.csv", "curves.png")  # what a run writes before its first checkpoint


def is_unstarted(folder: Path) -> bool:
    """A run folder holding only what a run writes before its first checkpoint (a failed start)."""
    names = {p.name for p in folder.iterdir()}
    return "last.pt" not in names and names <= {*RUN_FILES, MARKER}


def start(out: Path, cfg: TrainConfig, overwrite: bool) -> None:
    """Make `out` the empty run folder of a new run, holding its config.yaml."""
    if out.exists() and not out.is_dir():
        raise VinetrainError(f"{out}: exists and is not a folder")
    if is_nonempty_dir(out) and not is_unstarted(out):
        if not overwrite:
            raise VinetrainError(f"{out}: run folder exists and is not empty "
                                 f"(pass --overwrite to replace it, or --resume {out} to continue it)")
        refuse_foreign("--out", out)
        shutil.rmtree(out)
    elif out.exists():
        for name in RUN_FILES:  # a run that failed before its first epoch: nothing worth keeping
            (out / name).unlink(missing_ok=True)
    out.mkdir(parents=True, exist_ok=True)
    mark_output(out)
    write_config(out, cfg)


def write_config(out: Path, cfg: TrainConfig) -> Path:
    return atomic_write_text(out / "config.yaml", dump_yaml(cfg))
