"""The on-disk layout of a built data set (DS), shared by the builder and every reader.

DS/images/<id>.png     RGB, size x size
DS/masks/<id>.png      0/255 canopy mask, size x size
DS/depth/<id>.png      uint16 millimetres, only for sources that had depth
DS/ignore/<id>.png     0/255, 255 = a pixel left out of the loss and of every metric; only for samples with some
DS/manifest.csv        one row per sample, columns MANIFEST_COLUMNS
DS/dataset.json        how it was built (size, test site, validation share, seed, counts)
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal, get_args

from vinetrain.core.errors import VinetrainError
from vinetrain.core.io import read_csv, read_json

MANIFEST_COLUMNS = ("id", "source", "site", "orientation", "split", "image", "mask", "depth", "sha256")
Split = Literal["train", "val", "test"]  # the one declaration of the choice
SPLITS: tuple[Split, ...] = get_args(Split)


@dataclass(frozen=True)
class Sample:
    id: str
    source: str
    site: str
    orientation: str
    split: str
    image: str  # relative to the data set root
    mask: str
    depth: str  # "" when the source had no depth
    sha256: str


def ignore_path(sample: Sample) -> str:
    """Where a sample's pixels to leave out are, relative to the data set root (the file exists only for samples
    that have some: data sets built before ignore masks existed read as they were)."""
    return f"ignore/{Path(sample.mask).name}"


def read_manifest(root: str | Path) -> list[Sample]:
    root = Path(root)
    path = root / "manifest.csv"
    if not path.is_file():
        raise VinetrainError(
            f"{root}: not a vinetrain data set (no manifest.csv; build one with `vinetrain build-dataset`)"
        )
    rows = read_csv(path)
    if rows and set(MANIFEST_COLUMNS) - set(rows[0]):
        missing = ", ".join(sorted(set(MANIFEST_COLUMNS) - set(rows[0])))
        raise VinetrainError(f"{path}: missing column(s) {missing}")
    return [Sample(**{key: row[key] for key in MANIFEST_COLUMNS}) for row in rows]


def read_info(root: str | Path) -> dict:
    path = Path(root) / "dataset.json"
    info = read_json(path) if path.is_file() else {}
    if not isinstance(info, dict):
        raise VinetrainError(f"{path}: expected a JSON object")
    return info


def select_split(samples: list[Sample], split: str) -> list[Sample]:
    if split not in SPLITS:
        raise VinetrainError(f"unknown split {split!r}; choose one of {', '.join(SPLITS)}")
    return [s for s in samples if s.split == split]
