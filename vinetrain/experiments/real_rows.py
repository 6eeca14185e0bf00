"""A network on real labelled rows: as it is (zero real labels), and fine-tuned on a few of them.

    real_rows(FOLDER, OUT, PRETRAINED) -> OUT/real_rows.json and OUT/real_rows.md

FOLDER holds images/, masks/ and, where needed, ignore/ (as ../shared/real-frames and `vinetrain data get` write
them). Zero-shot: the network scored on every frame. Then, for each N of `counts`, the N frames spread over the
folder's name order (few_shot.spread: chosen by position, never by score) are fine-tuned on as the few-shot
curve does (vinetrain.experiments.few_shot: set steps, no early stopping, the last weights scored), and scored on
the OTHER frames, beside the pretrained network on those same frames. Given several learning rates, each
fine-tune's is chosen by leave-one-out inside its N frames (each rate fine-tunes on N - 1 of them and is scored
on the one left out), so the choice never sees the frames the result is scored on. Each network also steers: the SPC
controller's corridor abscissa on each frame alone (real folders have no depth, and their frames are no drive,
so neither the depth cut nor the fusion of consecutive masks applies) from the network's mask against the same
from the true mask, as the mean absolute difference in columns of the 224-wide mask.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vinetrain.control.spc import SPCController
from vinetrain.core.errors import VinetrainError
from vinetrain.core.io import atomic_write_text, read_mask, read_rgb, write_json
from vinetrain.core.progress import console
from vinetrain.core.run import RunOptions
from vinetrain.dataset.build import DatasetSettings, build_dataset
from vinetrain.dataset.layout import Sample, read_manifest
from vinetrain.experiments.few_shot import FewShotSettings, fine_tune, run_data, score, spread
from vinetrain.runtime.predictor import load_model
from vinetrain.runtime.preprocess import resize_area, to_network_input

# A fine-tune on real frames from a pretrained network: chosen over 2.5e-4..2e-3 by leave-one-out inside the five
# choice frames (docs/real_rows.md); the synthetic few-shot curve keeps FewShotSettings.pretrained_lr.
REAL_FRAMES_LR = 2e-3


@dataclass
class RealSite:
    """The frames of a real folder, built once into a data set, with the frames a run is scored on (`test`):
    what few_shot.fine_tune and run_data need of a site."""

    name: str
    refined_ds: Path  # the frames the fine-tunes train on (their own masks: real labels)
    truth_ds: Path
    samples: list[Sample]
    test: list[Sample]
    realism: str = "real"


def load_site(folder: Path, out: Path) -> RealSite:
    built = out / "data" / "real"
    if not (built / "manifest.csv").is_file():
        build_dataset([folder], built, DatasetSettings(val=0.0), RunOptions(overwrite=True))
    samples = sorted(read_manifest(built), key=lambda sample: sample.id)
    if len(samples) < 2:
        raise VinetrainError(f"{folder}: {len(samples)} labelled frame(s); the real-frame variant needs at least 2")
    return RealSite(folder.name, built, built, samples, samples)


def corridor_columns(mask: np.ndarray) -> float | None:
    """SPC's corridor abscissa on one mask alone, or None where it finds none (a fault)."""
    return SPCController().step(mask).abscissa


def steering(model: Path, site: RealSite, samples: Sequence[Sample]) -> dict:
    """Mean absolute difference of the corridor abscissa from the network's mask and from the true one."""
    predictor = load_model(model, "cpu")
    height, width = predictor.input_size
    differences, faults = [], 0
    for sample in samples:
        rgb = read_rgb(site.truth_ds / sample.image)
        predicted = predictor.predict(to_network_input(rgb, (height, width)))[0, 0] > predictor.threshold
        truth = resize_area(read_mask(site.truth_ds / sample.mask).astype(np.float32), (height, width)) > 0.5
        ours, true = corridor_columns(predicted), corridor_columns(truth)
        if ours is None or true is None:
            faults += ours is None and true is not None
            continue
        differences.append(abs(ours - true))
    return {"abscissa_mad_px": round(float(np.mean(differences)), 2) if differences else None,
            "frames_steered": len(differences), "faults": faults, "width": width}


def choose_lr(out: Path, site: RealSite, chosen: Sequence[Sample], pretrained: Path, lrs: Sequence[float],
              settings: FewShotSettings) -> dict[str, dict[str, float]]:
    """Leave-one-out inside `chosen`: {lr: {"mean": held-out IoU, frame id: its IoU}} for each of `lrs`."""
    table = {}
    for lr in lrs:
        tuned = dataclasses.replace(settings, pretrained_lr=lr)
        held_out = {}
        for held in chosen:
            rest = [sample for sample in chosen if sample.id != held.id]
            name = f"real-{len(chosen)}-lr{lr:g}-without-{held.id}"
            held_out[held.id] = fine_tune(out, name, dataclasses.replace(site, test=[held]), rest, pretrained,
                                          tuned.steps, tuned)["iou"]
        table[f"{lr:g}"] = {"mean": round(float(np.mean(list(held_out.values()))), 4), **held_out}
    return table


def real_rows(folder: str | Path, out: str | Path, pretrained: str | Path, counts: Sequence[int] = (5,),
              settings: FewShotSettings = FewShotSettings(), lrs: Sequence[float] = ()) -> dict:
    """`lrs`: the learning rates each fine-tune chooses from by leave-one-out (none or one: settings' or that one,
    no choice)."""
    folder, out, pretrained = Path(folder), Path(out), Path(pretrained)
    labelled = len([path for path in (folder / "masks").glob("*") if path.is_file()])
    if max(counts) >= labelled:
        raise VinetrainError(f"counts {list(counts)}: each must leave frames to score on ({labelled} masks in "
                             f"{folder / 'masks'})")
    if len(lrs) > 1 and min(counts) < 2:
        raise VinetrainError(f"counts {list(counts)}: choosing among learning rates {list(lrs)} leaves one frame "
                             "out of each count's frames, so each count must be at least 2")
    if len(lrs) == 1:
        settings = dataclasses.replace(settings, pretrained_lr=lrs[0])
    site = load_site(folder, out)
    everything = run_data(out / "data" / "runs" / "zero-shot", site, site.samples[:1], settings.epoch_images)
    results: dict = {"folder": str(folder), "frames": len(site.samples), "pretrained": str(pretrained),
                     "zero_shot": {**score(out, "zero-shot", pretrained, everything),
                                   **steering(pretrained, site, site.samples)},
                     "fine_tuned": {}}
    console.print(f"zero real labels, all {len(site.samples)} frames: {results['zero_shot']}")
    for n in counts:
        chosen_index = spread(len(site.samples), n)
        chosen = [site.samples[i] for i in chosen_index]
        site.test = [s for i, s in enumerate(site.samples) if i not in chosen_index]
        before = score(out, f"zero-shot-on-{n}", pretrained,
                       run_data(out / "data" / "runs" / f"zero-shot-on-{n}", site, chosen, settings.epoch_images))
        lr_choice = choose_lr(out, site, chosen, pretrained, lrs, settings) if len(lrs) > 1 else {}
        lr = max(lrs, key=lambda rate: lr_choice[f"{rate:g}"]["mean"]) if lr_choice else settings.pretrained_lr
        tuned_settings = dataclasses.replace(settings, pretrained_lr=lr)
        tuned = fine_tune(out, f"real-{n}", site, chosen, pretrained, settings.steps, tuned_settings)
        model = out / "runs" / f"real-{n}" / "last.pt"
        results["fine_tuned"][str(n)] = {
            "frames": [s.id for s in chosen], "scored_on": [s.id for s in site.test], "lr": lr,
            "lr_choice": lr_choice,
            "pretrained_on_these": {**before, **steering(pretrained, site, site.test)},
            "fine_tuned": {**tuned, **steering(model, site, site.test)}}
        console.print(f"fine-tuned on {n} real frames, scored on the other {len(site.test)}: "
                      f"{results['fine_tuned'][str(n)]['fine_tuned']['iou']}")
    write_json(out / "real_rows.json", results)
    atomic_write_text(out / "real_rows.md", table(results))
    return results


def table(results: dict) -> str:
    zero = results["zero_shot"]
    lines = ["| network | scored on | IoU | pixel accuracy | corridor abscissa vs true mask's (px at 224) |",
             "|---|---|---|---|---|",
             f"| pretrained, zero real labels | all {results['frames']} frames | {zero['iou']:.3f} | "
             f"{zero['pixel_accuracy']:.3f} | {_mad(zero)} |"]
    for n, run in results["fine_tuned"].items():
        others = len(run["scored_on"])
        for name, scores in (("pretrained, zero real labels", run["pretrained_on_these"]),
                             (f"fine-tuned on {n} real frames", run["fine_tuned"])):
            lines.append(f"| {name} | the other {others} | {scores['iou']:.3f} | {scores['pixel_accuracy']:.3f} | "
                         f"{_mad(scores)} |")
    choices = [f"- fine-tuned on {n}: lr {run['lr']:g}, chosen by leave-one-out inside those {n} frames (mean "
               "held-out IoU " + ", ".join(f"{lr} {scores['mean']:.3f}" for lr, scores in run["lr_choice"].items())
               + ")" for n, run in results["fine_tuned"].items() if run.get("lr_choice")]
    return "\n".join(lines + ([""] + choices if choices else [])) + "\n"


def _mad(scores: dict) -> str:
    if scores["abscissa_mad_px"] is None:
        return f"no frame steered ({scores['faults']} faults)"
    return f"{scores['abscissa_mad_px']:.1f} ({scores['frames_steered']} frames, {scores['faults']} faults)"
