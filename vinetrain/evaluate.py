"""`vinetrain evaluate`: the paper's segmentation metrics on one split of a data set.

IoU and pixel accuracy of the masks thresholded at `threshold` are computed per image and averaged over images,
as the paper reports them; precision at IoU > t is the share of images whose IoU exceeds t. Every figure is
given overall, per site and per orientation. Overlays of the best and worst frames show where the errors are
(green: canopy found, red: false canopy, blue: missed canopy).
"""

from __future__ import annotations

import warnings
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from vinetrain.core import paper
from vinetrain.core.config import at_least, in_range, one_of, setting
from vinetrain.core.errors import VinetrainError, VinetrainWarning
from vinetrain.core.io import check_outputs, refuse_overlap, write_json, write_rgb
from vinetrain.core.metrics import per_image_scores, summarize
from vinetrain.core.overlay import paint
from vinetrain.core.progress import console as shared_console
from vinetrain.dataset.split import SplitImages
from vinetrain.runtime.predictor import Predictor, load_model

OVERLAY_COLOURS = {"tp": (0, 200, 0), "fp": (230, 0, 0), "fn": (0, 90, 255)}
SPLITS = ("train", "val", "test")
SOURCE = "evaluate settings"


@dataclass(frozen=True)
class EvaluateSettings:
    split: str = setting("test", "train, val or test (test: the held-out site).")
    threshold: float | None = setting(None, "Threshold on the sigmoid output (unset: the model's own, from training "
                                      f"or the ONNX file's metadata; the paper's {paper.SEG_THRESHOLD}).")
    batch_size: int = setting(16, "Images per inference.")
    overlays: int = setting(3, "Overlays written of the best and of the worst frames each.")

    def __post_init__(self) -> None:
        one_of(SOURCE, "split", self.split, SPLITS)
        if self.threshold is not None:
            in_range(SOURCE, "threshold", self.threshold, 0.0, 1.0, low_open=True, high_open=True)
        at_least(SOURCE, "batch_size", self.batch_size, 1)
        at_least(SOURCE, "overlays", self.overlays, 0)


@dataclass(frozen=True)
class Evaluation:
    metrics: dict  # iou, pixel_accuracy, precision_at_iou, per_site, per_orientation, n_images
    json: Path
    overlays: list[Path]


def _check_sizes(dataset: SplitImages, predictor: Predictor) -> None:
    image, _ = dataset.load(0)
    if tuple(image.shape[:2]) != tuple(predictor.input_size):
        raise VinetrainError(
            f"{dataset.root}: images are {image.shape[1]}x{image.shape[0]} but the model was trained on "
            f"{predictor.input_size[1]}x{predictor.input_size[0]}; build the data set at the model's size"
        )


def overlay(image: np.ndarray, predicted: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """RGB uint8: the frame beside it with true positives, false positives and misses coloured."""
    regions = [(predicted & truth, OVERLAY_COLOURS["tp"]), (predicted & ~truth, OVERLAY_COLOURS["fp"]),
               (~predicted & truth, OVERLAY_COLOURS["fn"])]
    return np.concatenate([image, paint(image, regions, 0.55)], axis=1)


def score_images(predictor: Predictor, dataset: SplitImages, threshold: float,
                 batch_size: int = 16) -> tuple[np.ndarray, np.ndarray]:
    """Per-image IoU (NaN without true canopy) and pixel accuracy of `predictor` on every image of `dataset`."""
    ious, accuracies = np.zeros(len(dataset)), np.zeros(len(dataset))
    for chunk, images, masks in dataset.batches(list(range(len(dataset))), batch_size):
        ious[chunk], accuracies[chunk] = per_image_scores(predictor.predict(images), masks, threshold)
    return ious, accuracies


def evaluate(model: str | Path, data: str | Path, split: str = "test", threshold: float | None = None,
             json_path: str | Path | None = None, out: str | Path | None = None, device: str = "auto",
             batch_size: int = 16, n_overlays: int = 3, overwrite: bool = False) -> Evaluation:
    """Score checkpoint (or ONNX file) `model` on `split` of DS `data`; write the JSON and the overlays.

    `threshold` defaults to the model's own (its training config's, or an exported file's metadata; the paper's
    0.9 unless changed).

    Files go to `out` (default: MODEL's folder / eval-SPLIT); the JSON to `json_path` (default out/metrics.json),
    and when only `json_path` is given the overlays go next to it. An existing JSON, or an overlay folder of its
    own that is not empty, is refused unless `overwrite`.
    """
    EvaluateSettings(split, threshold, batch_size, n_overlays)  # the same checks as on the command line
    beside_json = out is None and json_path is not None  # the user's folder: only our files in it are checked
    if out is None:
        out = Path(json_path).parent if json_path is not None else Path(model).parent / f"eval-{split}"
    out = Path(out)
    json_path = Path(json_path) if json_path is not None else out / "metrics.json"
    refuse_overlap(out, [data, model], replaces_out=False)
    check_outputs({"--json": json_path, **({} if beside_json else {"--out": out})}, [data, model], overwrite,
                  folders=("--out",))
    predictor = load_model(model, device)
    threshold = predictor.threshold if threshold is None else threshold
    dataset = SplitImages(data, split)
    if len(dataset) == 0:
        raise VinetrainError(f"{data}: the {split!r} split is empty; nothing to evaluate")
    _check_sizes(dataset, predictor)

    ious, accuracies = score_images(predictor, dataset, threshold, batch_size)
    metrics = summarize(ious, accuracies)
    for key, attribute in (("per_site", "site"), ("per_orientation", "orientation")):
        groups: dict[str, list[int]] = defaultdict(list)
        for index, sample in enumerate(dataset.samples):
            groups[getattr(sample, attribute)].append(index)
        metrics[key] = {name: summarize(ious[idx], accuracies[idx]) for name, idx in sorted(groups.items())}
    for key in ("n_images", "empty_truth"):  # last, after the groups, for a readable JSON
        metrics[key] = metrics.pop(key)
    if metrics["iou"] is None:
        warnings.warn(f"{data}: no image of the {split!r} split has canopy in its mask, so IoU and precision are "
                      "undefined; only pixel accuracy and the false-positive rate are reported (were the masks "
                      "exported empty?)", VinetrainWarning, stacklevel=2)

    write_json(json_path, metrics)
    overlays = _write_overlays(predictor, dataset, ious, threshold, out, n_overlays, batch_size)
    return Evaluation(metrics=metrics, json=json_path, overlays=overlays)


def _write_overlays(predictor: Predictor, dataset: SplitImages, ious: np.ndarray, threshold: float,
                    out: Path, n: int, batch_size: int) -> list[Path]:
    order = np.argsort(ious, kind="stable")
    n = min(n, len(order) // 2 if len(order) > 1 else len(order))
    picks = [("best", rank, int(i)) for rank, i in enumerate(order[::-1][:n], 1)]
    picks += [("worst", rank, int(i)) for rank, i in enumerate(order[:n], 1)]
    names = {i: f"{kind}{rank}_{dataset.samples[i].id}.png" for kind, rank, i in picks}
    paths = []
    for chunk, images, masks in dataset.batches([i for _, _, i in picks], batch_size):
        predicted = predictor.predict(images)[:, 0] > threshold
        for j, index in enumerate(chunk):
            rgb = (images[j].transpose(1, 2, 0) * 255).round().astype(np.uint8)
            paths.append(write_rgb(out / names[index], overlay(rgb, predicted[j], masks[j, 0] > 0.5)))
    return paths


def _figure(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.3f}"


def print_report(evaluation: Evaluation, console: Console | None = None) -> None:
    console = console or shared_console
    levels = list(evaluation.metrics["precision_at_iou"])
    table = Table(title=f"segmentation, P>t: share of images with IoU > t ({evaluation.json})")
    for name in ("group", "images", "IoU", "acc", *(f"P>{level}" for level in levels), "no canopy (FP rate)"):
        table.add_column(name, justify="right")

    def add(name: str, row: dict) -> None:
        empty = row["empty_truth"]
        empty_text = f"{empty['n_images']} ({_figure(empty['false_positive_rate'])})" if empty["n_images"] else "0"
        table.add_row(name, str(row["n_images"]), _figure(row["iou"]), _figure(row["pixel_accuracy"]),
                      *(_figure(row["precision_at_iou"][level]) for level in levels), empty_text)

    add("all", evaluation.metrics)
    for key in ("per_site", "per_orientation"):
        for name, row in evaluation.metrics[key].items():
            add(name, row)
    console.print(table)
    if evaluation.overlays:
        console.print(f"overlays: {evaluation.overlays[0].parent} ({len(evaluation.overlays)} frames)")
