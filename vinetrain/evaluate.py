"""`vinetrain evaluate`: the paper's segmentation metrics on one split of a data set.

IoU and pixel accuracy of the masks thresholded at `threshold` are computed per image and averaged over images,
as the paper reports them; precision at IoU > t is the share of images whose IoU exceeds t. Every figure is
given overall, per site and per orientation. Overlays of the best and worst frames show where the errors are
(green: canopy found, red: false canopy, blue: missed canopy).
"""

from __future__ import annotations

import contextlib
import warnings
from collections import defaultdict
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from vinetrain.core import paper
from vinetrain.core.config import at_least, check_choices, in_range, setting
from vinetrain.core.errors import VinetrainError, VinetrainWarning
from vinetrain.core.io import check_outputs, staged_dir, write_csv, write_json, write_rgb
from vinetrain.core.metrics import mask_scores, summarize
from vinetrain.core.overlay import paint
from vinetrain.core.progress import console as shared_console
from vinetrain.core.progress import track
from vinetrain.core.run import RunOptions
from vinetrain.dataset.labelled import LabelledFolder, pair_folders
from vinetrain.dataset.layout import Split
from vinetrain.dataset.split import SplitImages
from vinetrain.runtime.postprocess import full_size_mask
from vinetrain.runtime.predictor import Predictor, load_model
from vinetrain.runtime.preprocess import to_network_input

OVERLAY_COLOURS = {"tp": (0, 200, 0), "fp": (230, 0, 0), "fn": (0, 90, 255), "ignored": (128, 128, 128)}
SOURCE = "evaluate settings"


@dataclass(frozen=True)
class EvaluateSettings:
    split: Split = setting("test", "The split to score (test: the held-out site).")
    threshold: float | None = setting(None, "Threshold on the sigmoid output (unset: the model's own, from training "
                                      f"or the ONNX file's metadata; the paper's {paper.SEG_THRESHOLD}).")
    batch_size: int = setting(16, "Images per inference.")
    overlays: int = setting(3, "Overlays written of the best and of the worst frames each.")

    def __post_init__(self) -> None:
        check_choices(SOURCE, self)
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
            f"{predictor.input_size[1]}x{predictor.input_size[0]}; build the data set at the model's size, or "
            "evaluate the images at their own size with --images and --masks"
        )


def overlay(image: np.ndarray, predicted: np.ndarray, truth: np.ndarray,
            ignore: np.ndarray | None = None) -> np.ndarray:
    """RGB uint8: the frame beside it with true positives, false positives and misses coloured (and the pixels
    left out grey)."""
    counted = ~ignore if ignore is not None else np.ones_like(truth)
    regions = [(predicted & truth & counted, OVERLAY_COLOURS["tp"]),
               (predicted & ~truth & counted, OVERLAY_COLOURS["fp"]),
               (~predicted & truth & counted, OVERLAY_COLOURS["fn"]), (~counted, OVERLAY_COLOURS["ignored"])]
    return np.concatenate([image, paint(image, regions, 0.55)], axis=1)


# (index, RGB uint8, predicted, truth, pixels left out or None) of each frame scored
Scored = tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]


def _dataset_frames(predictor: Predictor, dataset: SplitImages, threshold: float, indices: list[int],
                    batch_size: int) -> Iterator[Scored]:
    for chunk, images, targets in dataset.batches(indices, batch_size):
        predicted = predictor.predict(images)[:, 0] > threshold
        for j, index in enumerate(chunk):
            rgb = (images[j].transpose(1, 2, 0) * 255).round().astype(np.uint8)
            ignore = targets[j, 0] < 0
            yield index, rgb, predicted[j], targets[j, 0] > 0.5, ignore if ignore.any() else None


def _folder_frames(predictor: Predictor, folder: LabelledFolder, threshold: float, indices: list[int],
                   batch_size: int) -> Iterator[Scored]:
    """Each frame at its own size: the network's probabilities resized to the mask's size, then thresholded,
    as `predict` writes them."""
    for start in range(0, len(indices), batch_size):
        chunk = indices[start : start + batch_size]
        loaded = [folder.load(i) for i in chunk]
        batch = np.concatenate([to_network_input(rgb, predictor.input_size) for rgb, _, _ in loaded])
        for index, (rgb, truth, ignore), probabilities in zip(chunk, loaded, predictor.predict(batch)[:, 0],
                                                              strict=True):
            yield index, rgb, full_size_mask(probabilities, truth.shape, threshold), truth, ignore


def _scores(frames: Iterator[Scored], n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-frame IoU (NaN without true canopy), pixel accuracy and share of pixels left out."""
    ious, accuracies, ignored = np.zeros(n), np.zeros(n), np.zeros(n)
    for index, _, predicted, truth, ignore in track(frames, "evaluating", total=n):
        ious[index], accuracies[index] = mask_scores(predicted, truth, ignore)
        ignored[index] = 0.0 if ignore is None else ignore.mean()
    return ious, accuracies, ignored


def score_images(predictor: Predictor, dataset: SplitImages, threshold: float,
                 batch_size: int = 16) -> tuple[np.ndarray, np.ndarray]:
    """Per-image IoU (NaN without true canopy) and pixel accuracy of `predictor` on every image of `dataset`."""
    frames = _dataset_frames(predictor, dataset, threshold, list(range(len(dataset))), batch_size)
    return _scores(frames, len(dataset))[:2]


@dataclass(frozen=True)
class _Outputs:
    json: Path
    frames: Path  # the per-frame CSV
    overlays: Path  # the folder of the overlays
    folder: Path | None  # --out, built whole; None: the user's folder beside --json, where only our files go
    checks: dict[str, Path]

    @staticmethod
    def of(json_path: str | Path | None, out: str | Path | None, default: Path) -> _Outputs:
        """--out holds metrics.json (unless --json names another place), frames.csv and the overlays; --json
        alone puts X.frames.csv and the folder X.overlays/ beside X.json (the folder may hold other files, and
        a second evaluation there must not replace the first's overlays)."""
        if out is None and json_path is not None:
            json_path = Path(json_path)
            frames, overlays = json_path.with_suffix(".frames.csv"), json_path.with_suffix(".overlays")
            return _Outputs(json_path, frames, overlays, None,
                            {"--json": json_path, "the per-frame CSV": frames, "the overlays": overlays})
        out = Path(out) if out is not None else default
        json_path = Path(json_path) if json_path is not None else out / "metrics.json"
        checks = {"--out": out} if out.resolve() in json_path.resolve().parents else {"--out": out, "--json": json_path}
        return _Outputs(json_path, out / "frames.csv", out, out, checks)


def evaluate(model: str | Path, data: str | Path | None = None, settings: EvaluateSettings | None = None,
             run: RunOptions | None = None, *, json_path: str | Path | None = None, out: str | Path | None = None,
             images: str | Path | None = None, masks: str | Path | None = None, ignore: str | Path | None = None,
             skip_unpaired: bool = False) -> Evaluation:
    """Score checkpoint (or ONNX file) `model` on the settings' split of DS `data`, or on the folders `images` and
    `masks` (with `ignore`: pixels to leave out; each frame at its own size, vinetrain.dataset.labelled); write
    the JSON, the per-frame CSV and the overlays.

    The settings' threshold defaults to the model's own (its training config's, or an exported file's metadata;
    the paper's 0.9 unless changed).

    Files go to `out` (default: MODEL's folder / eval-SPLIT, or eval-FOLDER), built whole; the JSON to
    `json_path` (default out/metrics.json). When only `json_path` is given the per-frame CSV and a folder of
    overlays go beside it, named after it. Existing outputs are refused unless the run options' `overwrite`.
    """
    settings, run = settings or EvaluateSettings(), run or RunOptions()
    split, batch_size, overwrite = settings.split, settings.batch_size, run.overwrite
    if (data is None) == (images is None):
        raise VinetrainError("evaluate: give either --data (a data set) or --images and --masks (labelled folders)")
    if images is not None and masks is None:
        raise VinetrainError("evaluate: --images needs --masks, the true masks of the same names")
    if images is None and (masks is not None or ignore is not None):
        raise VinetrainError("evaluate: --masks and --ignore go with --images, not with --data (a data set "
                             "carries its own)")
    inputs = [path for path in (model, data, images, masks, ignore) if path is not None]
    label = split if images is None else _folder_label(Path(images))
    outputs = _Outputs.of(json_path, out, Path(model).parent / f"eval-{label}")
    check_outputs(outputs.checks, inputs, overwrite, folders=("--out", "the overlays"))
    if data is not None:
        dataset = SplitImages(data, split)
        if len(dataset) == 0:
            raise VinetrainError(f"{data}: the {split!r} split is empty; nothing to evaluate")
        ids = [sample.id for sample in dataset.samples]
    else:
        assert images is not None and masks is not None  # checked above: no --data, so --images and --masks
        folder = pair_folders(images, masks, ignore, skip_unpaired)
        ids = folder.ids
    predictor = load_model(model, run.device)
    threshold = predictor.threshold if settings.threshold is None else settings.threshold
    if data is not None:
        _check_sizes(dataset, predictor)

        def frames(indices: list[int]) -> Iterator[Scored]:
            return _dataset_frames(predictor, dataset, threshold, indices, batch_size)
    else:
        def frames(indices: list[int]) -> Iterator[Scored]:
            return _folder_frames(predictor, folder, threshold, indices, batch_size)

    ious, accuracies, ignored = _scores(frames(list(range(len(ids)))), len(ids))
    metrics = summarize(ious, accuracies)
    # A folder has no sites or orientations to group by: the groups are empty, the keys those of a data set.
    described = [{"site": s.site, "orientation": s.orientation} for s in dataset.samples] if data is not None \
        else [{} for _ in ids]
    for key, attribute in (("per_site", "site"), ("per_orientation", "orientation")):
        groups: dict[str, list[int]] = defaultdict(list)
        for index, known in enumerate(described):
            if attribute in known:
                groups[known[attribute]].append(index)
        metrics[key] = {name: summarize(ious[idx], accuracies[idx]) for name, idx in sorted(groups.items())}
    for key in ("n_images", "empty_truth"):  # last, after the groups, for a readable JSON
        metrics[key] = metrics.pop(key)
    if metrics["iou"] is None:
        what = f"the {split!r} split" if data is not None else "the folder"
        warnings.warn(f"{data if data is not None else masks}: no image of {what} has canopy in its mask, so IoU "
                      "and precision are undefined; only pixel accuracy and the false-positive rate are reported "
                      "(were the masks exported empty?)", VinetrainWarning, stacklevel=2)

    rows = [{"frame": frame_id, **known, "iou": "" if np.isnan(iou) else f"{iou:.6f}",
             "pixel_accuracy": f"{accuracy:.6f}", "ignored_share": f"{share:.6f}"}
            for frame_id, known, iou, accuracy, share in zip(ids, described, ious, accuracies, ignored, strict=True)]
    picks = _picks(ious, settings.overlays, ids)
    with contextlib.ExitStack() as stack:
        folder_out = stack.enter_context(staged_dir(outputs.folder, overwrite)) if outputs.folder else None

        def placed(path: Path) -> Path:  # inside --out: into its staging folder
            if folder_out is None or outputs.folder is None or outputs.folder.resolve() not in path.resolve().parents:
                return path
            return folder_out / path.resolve().relative_to(outputs.folder.resolve())

        write_json(placed(outputs.json), metrics)
        write_csv(placed(outputs.frames), rows)
        if picks:
            overlay_dir = folder_out if folder_out is not None else \
                stack.enter_context(staged_dir(outputs.overlays, overwrite))
            for index, rgb, predicted, truth, ignore_mask in frames(sorted(picks)):
                write_rgb(overlay_dir / picks[index], overlay(rgb, predicted, truth, ignore_mask))
    return Evaluation(metrics=metrics, json=outputs.json,
                      overlays=sorted(outputs.overlays / name for name in picks.values()))


def _folder_label(images: Path) -> str:
    """The name an evaluation of a folder goes by: the site's (SITE/images), else the folder's."""
    images = images.resolve()
    return images.parent.name if images.name == "images" else images.name


def _picks(ious: np.ndarray, n: int, ids: list[str]) -> dict[int, str]:
    """Index -> overlay file name of the `n` best and the `n` worst frames."""
    order = np.argsort(ious, kind="stable")
    n = min(n, len(order) // 2 if len(order) > 1 else len(order))
    picks = [("best", rank, int(i)) for rank, i in enumerate(order[::-1][:n], 1)]
    picks += [("worst", rank, int(i)) for rank, i in enumerate(order[:n], 1)]
    return {i: f"{kind}{rank}_{ids[i]}.png" for kind, rank, i in picks}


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
