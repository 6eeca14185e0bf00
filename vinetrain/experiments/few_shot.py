"""The few-shot curve: test IoU on an unseen site after fine-tuning a network on N annotated frames of it, against
the same frames from scratch and against scratch on all of the site's frames.

The site is a folder as `vinetrain synth` writes it; its rough VIA polygons are refined by annotate-refine, as a
user would have them, and the test frames are scored against the TRUE masks. Each drive is split into a pool (its
first frames) and a test block (its last `test_block` frames), `gap` frames apart, so that no test frame is a
near-duplicate of a pool frame. Every fine-tune runs a set number of optimizer steps, not epochs: an epoch is the
chosen frames repeated to `epoch_images` images, so 5 frames get as much training as 50. The recipe runs without
early stopping (a user with 10 frames has no others to validate on) and is scored after its last step.

scripts/few_shot.py runs it from `vinetrain pretrain`'s network for docs/results.md (with pre-annotate's choice of
frames against random ones); the demo's few_shot stage runs it from the demo's own network. Every fine-tune's
scores are kept in OUT/results/NAME.json and reused by a later run over the same OUT.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np
import yaml
from rich.console import Console

from vinetrain.annotations.annotate import annotate_refine
from vinetrain.annotations.settings import AnnotateSettings
from vinetrain.core.config import at_least, find_config, in_range, load_config, setting
from vinetrain.core.errors import VinetrainError
from vinetrain.core.figures import pyplot, write_figure
from vinetrain.core.io import atomic_write_text, read_json, read_rgb, write_csv, write_json
from vinetrain.core.progress import console as shared_console
from vinetrain.core.run import RunOptions
from vinetrain.dataset.build import DatasetSettings, build_dataset
from vinetrain.dataset.layout import MANIFEST_COLUMNS, Sample, read_manifest
from vinetrain.evaluate import EvaluateSettings, evaluate
from vinetrain.preannotate import probabilities, select_frames, uncertainty
from vinetrain.runtime.predictor import load_model
from vinetrain.train.config import TrainConfig

SOURCE = "few-shot settings"
ORIENTATIONS = ("centre", "left", "right")


@dataclass(frozen=True)
class FewShotSettings:
    counts: list[int] = setting(help="Annotated frame counts of the curve, increasing.",
                                factory=lambda: [5, 10, 20, 50])
    select: int = setting(10, "Frames of the goal check and of pre-annotate's selection against random frames: "
                          "one of counts.")
    draws: int = setting(3, "Sets of random frames pre-annotate's selection is compared with (0: no comparison).")
    steps: int = setting(200, "Optimizer steps of each fine-tune on N frames (batch: the recipe's).")
    baseline_steps: int = setting(600, "Optimizer steps of the baseline, from scratch on every pool frame.")
    test_block: int = setting(10, "Last frames of each drive scored against the true masks, never trained on.")
    gap: int = setting(2, "Frames of each drive left out between the pool and the test block (frames 0.9 m apart: "
                       "2 leave ~2 m).")
    epoch_images: int = setting(200, "Images of an epoch: the chosen frames in turn, each copy augmented anew (a "
                                "multiple of the counts shows each frame equally often).")
    pretrained_lr: float = setting(5e-4, "Learning rate of a fine-tune from the pretrained network (a quarter of "
                                   "train_demo's from-scratch lr: it starts near its optimum); from scratch, the "
                                   "recipe's.")
    threads: int = setting(1, "PyTorch CPU threads of each fine-tune (0: the cores free before each epoch).")
    recipe: str = setting("train_demo", "Training config (a YAML file or a bundled name) of every fine-tune; "
                          "epochs, threads, lr and pretrained are set per run.")
    goal: float = setting(0.95, "The issue's goal: `select` frames from the pretraining reach this share of the "
                          "baseline's IoU.")

    def __post_init__(self) -> None:
        if not self.counts or any(a >= b for a, b in zip(self.counts, self.counts[1:], strict=False)):
            raise VinetrainError(f"{SOURCE}: counts = {self.counts!r}: give at least one count, each once, "
                                 "in increasing order")
        at_least(SOURCE, "counts[0]", self.counts[0], 1)
        if self.select not in self.counts:
            raise VinetrainError(f"{SOURCE}: select = {self.select} is not one of counts "
                                 f"({', '.join(map(str, self.counts))}): the goal is read off the curve")
        for name, minimum in (("draws", 0), ("steps", 1), ("baseline_steps", 1), ("test_block", 1), ("gap", 0),
                              ("epoch_images", 1), ("threads", 0)):
            at_least(SOURCE, name, getattr(self, name), minimum)
        in_range(SOURCE, "pretrained_lr", self.pretrained_lr, 0.0, 1.0, low_open=True)
        in_range(SOURCE, "goal", self.goal, 0.0, 1.0, low_open=True)


# --- which frames: pure functions of counts, tested in tests/test_pretrain.py ---------------------------------

def split_drive(count: int, test: int = FewShotSettings.test_block,
                gap: int = FewShotSettings.gap) -> tuple[list[int], list[int]]:
    """(pool, test) indices of a drive of `count` frames: the last `test` frames, and before them all but `gap`."""
    if count < test + gap + 1:
        raise VinetrainError(f"a drive of {count} frames cannot hold a {test}-frame test block, a gap of {gap} and "
                             "a pool: render more frames, or choose a smaller test block and gap")
    return list(range(count - test - gap)), list(range(count - test, count))


def spread(n: int, count: int) -> list[int]:
    """`count` indices of range(n) spread over it: the middle of each of `count` (nearly) equal runs."""
    return [int(run[len(run) // 2]) for run in np.array_split(np.arange(n), count)]


def random_frames(n: int, count: int, seed: int) -> list[int]:
    return sorted(int(i) for i in np.random.default_rng(seed).choice(n, count, replace=False))


def epoch_rows(frames: Sequence[str], length: int = FewShotSettings.epoch_images) -> list[str]:
    """The frames in turn until `length` rows: an epoch of the same size whatever the number of frames."""
    return [frames[i % len(frames)] for i in range(length)]


# --- the site ---------------------------------------------------------------------------------------------------

class Site:
    """The unseen site `folder` (as `vinetrain synth` writes it), refined and built once into `work`: the pool's
    samples (refined masks) and the test block's (true masks), both in drive order."""

    def __init__(self, folder: Path, work: Path, settings: FewShotSettings, workers: int = 1) -> None:
        self.name = folder.name
        synth = read_json(folder.parent / "synth.json")
        assert isinstance(synth, dict)  # vinetrain synth's record of the site's folder
        self.realism: str = synth["realism"]
        refined = work / "refined"
        if not refined.is_dir():
            annotate_refine(folder / "via.json", folder / "images", refined, AnnotateSettings(workers=workers))
        source = work / "sources" / self.name  # the site as a user has it: images and refined masks
        if not (source / "manifest.csv").is_symlink():
            source.mkdir(parents=True, exist_ok=True)
            for name, target in (("images", folder / "images"), ("masks", refined),
                                 ("manifest.csv", folder / "manifest.csv")):
                (source / name).symlink_to(os.path.relpath(target, source))
        self.refined_ds, self.truth_ds = work / "data" / "refined", work / "data" / "truth"
        for ds, src in ((self.refined_ds, source), (self.truth_ds, folder)):
            if not (ds / "manifest.csv").is_file():
                build_dataset([src], ds, DatasetSettings(val=0.0, workers=workers), RunOptions(overwrite=True))
        refined_samples = {s.id: s for s in read_manifest(self.refined_ds)}
        truth = read_manifest(self.truth_ds)
        self.pool: list[Sample] = []
        self.test: list[Sample] = []
        for orientation in ORIENTATIONS:
            drive = sorted((s for s in truth if s.orientation == orientation), key=lambda s: s.id)
            pool, test = split_drive(len(drive), settings.test_block, settings.gap)
            self.pool += [refined_samples[drive[i].id] for i in pool]
            self.test += [drive[i] for i in test]


def _row(sample: Sample, root: Path, split: str, copy: int = 0) -> dict[str, str]:
    return {"id": f"{sample.id}#{copy}", "source": sample.source, "site": sample.site,
            "orientation": sample.orientation, "split": split, "image": str((root / sample.image).resolve()),
            "mask": str((root / sample.mask).resolve()), "depth": "", "sha256": ""}


class SiteData(Protocol):
    """What run_data and fine_tune read of a site: a Site, or real_rows' RealSite."""

    @property
    def name(self) -> str: ...
    @property
    def realism(self) -> str: ...
    @property
    def refined_ds(self) -> Path: ...
    @property
    def truth_ds(self) -> Path: ...
    @property
    def test(self) -> list[Sample]: ...


def run_data(folder: Path, site: SiteData, chosen: Sequence[Sample], epoch_images: int) -> Path:
    """A data set (manifest only, pointing into the built ones): train = `chosen` in turn to `epoch_images` rows,
    val = up to 4 of them (the loop needs a validation split; nothing is selected on it), test = the test block."""
    by_id = {s.id: s for s in chosen}
    rows = [_row(by_id[sample_id], site.refined_ds, "train", copy)
            for copy, sample_id in enumerate(epoch_rows([s.id for s in chosen], epoch_images))]
    rows += [_row(s, site.refined_ds, "val") for s in chosen[:4]]
    rows += [_row(s, site.truth_ds, "test") for s in site.test]
    write_csv(folder / "manifest.csv", rows, MANIFEST_COLUMNS)
    ignore = site.truth_ds / "ignore"
    if site.refined_ds == site.truth_ds and ignore.is_dir() and not (folder / "ignore").exists():
        (folder / "ignore").symlink_to(ignore.resolve())  # pixels to leave out, found by each mask's name
    write_json(folder / "dataset.json", {"size": 224, "test_site": site.name, "note": "vinetrain.experiments.few_shot"})
    return folder


def epochs_of(steps: int, settings: FewShotSettings, name: str = "steps") -> int:
    """The epochs of `steps` steps of the recipe's batch; refused unless they are whole epochs."""
    batch = load_config(TrainConfig, find_config(settings.recipe)).batch_size
    epochs, rest = divmod(steps * batch, settings.epoch_images)
    if rest:
        unit = settings.epoch_images // math.gcd(settings.epoch_images, batch)
        raise VinetrainError(f"{SOURCE}: {name} = {steps} is not a whole number of epochs of {settings.epoch_images} "
                             f"images in batches of {batch}: choose a multiple of {unit}")
    return epochs


def check_steps(settings: FewShotSettings) -> None:
    """Refuse steps that are not whole epochs now, before a site is rendered or refined, not after the curve."""
    for name in ("steps", "baseline_steps"):
        epochs_of(getattr(settings, name), settings, name)


def fine_tune(out: Path, name: str, site: SiteData, chosen: Sequence[Sample], pretrained: Path | None, steps: int,
              settings: FewShotSettings) -> dict:
    """Test IoU and pixel accuracy after `steps` steps on `chosen` (cached in OUT/results/NAME.json for the same
    frames, steps and learning rate)."""
    from vinetrain.train.loop import train  # torch: the demo's settings import this module without it

    cached = out / "results" / f"{name}.json"
    lr = settings.pretrained_lr if pretrained is not None else None  # None: the recipe's
    if cached.is_file():
        result = read_json(cached)
        assert isinstance(result, dict)  # this function's own record, below
        if (result.get("frames"), result.get("steps"), result.get("lr")) == ([s.id for s in chosen], steps, lr):
            return result
    epochs = epochs_of(steps, settings)
    start = time.perf_counter()
    data = run_data(out / "data" / "runs" / name, site, chosen, settings.epoch_images)
    recipe = yaml.safe_load(find_config(settings.recipe).read_text())
    recipe.update(epochs=epochs, patience=epochs + 1, max_minutes=None, threads=settings.threads,
                  pretrained=str(pretrained) if pretrained is not None else "none",
                  **({"lr": lr} if lr is not None else {}))
    config = atomic_write_text(out / "configs" / f"{name}.yaml", yaml.safe_dump(recipe, sort_keys=False))
    result = train(data, out / "runs" / name, load_config(TrainConfig, config), RunOptions(overwrite=True))
    scores = score(out, name, result.last, data)
    scores.update(frames=[s.id for s in chosen], steps=steps, lr=lr,
                  minutes=round((time.perf_counter() - start) / 60, 2))
    write_json(cached, scores)
    return scores


def score(out: Path, name: str, model: Path, data: Path) -> dict:
    metrics = evaluate(model, data, EvaluateSettings(overlays=0), RunOptions(overwrite=True),
                       out=out / "eval" / name).metrics
    return {"iou": round(metrics["iou"], 4), "pixel_accuracy": round(metrics["pixel_accuracy"], 4)}


def least_sure(site: Site, pretrained: Path, count: int) -> list[Sample]:
    """pre-annotate's `--select count` on the pool's frames (name order = drive order)."""
    predictor = load_model(pretrained, "cpu")
    scores = [uncertainty(probabilities(predictor, read_rgb(s.source)), predictor.threshold)
              for s in site.pool]
    return [site.pool[i] for i in select_frames(scores, count)]


# --- the experiment -------------------------------------------------------------------------------------------

def few_shot(folder: Path, out: Path, pretrained: Path, settings: FewShotSettings = FewShotSettings(),
             workers: int = 1, console: Console = shared_console) -> dict:
    """The curve from `pretrained` on the unseen site `folder` (and, with `settings.draws`, pre-annotate's
    selection against random frames) into `out`: OUT/few_shot.json (returned), OUT/few_shot.md (the tables) and
    OUT/few_shot.png, beside the site's refined masks and data sets (Site) and every fine-tune's run."""
    start = time.perf_counter()
    check_steps(settings)
    site = Site(folder, out, settings, workers)
    pool, counts, steps = site.pool, settings.counts, settings.steps
    if max(counts) > len(pool):
        raise VinetrainError(f"{SOURCE}: counts = {counts}: none may be above the pool's {len(pool)} frames")
    results: dict = {"site": site.name, "pool": len(pool), "test": len(site.test), "steps": steps, "counts": counts,
                     "pretrained": str(pretrained), "curve": {"pretrained": {}, "scratch": {}}}
    zero_data = run_data(out / "data" / "runs" / "zero-shot", site, pool, settings.epoch_images)
    results["zero_shot"] = score(out, "zero-shot", pretrained, zero_data)
    for n in counts:
        chosen = [pool[i] for i in spread(len(pool), n)]
        for init, weights in (("pretrained", pretrained), ("scratch", None)):
            results["curve"][init][str(n)] = fine_tune(out, f"{init}-{n}", site, chosen, weights, steps, settings)
            console.print(f"{init} {n} frames: {_cell(results['curve'][init][str(n)])}")
    results["baseline"] = fine_tune(out, "scratch-all", site, pool, None, settings.baseline_steps, settings)
    select = settings.select
    if settings.draws:
        results["selection"] = {
            "selected": fine_tune(out, f"selected-{select}", site, least_sure(site, pretrained, select), pretrained,
                                  steps, settings),
            "random": [fine_tune(out, f"random-{select}-{draw}", site,
                                 [pool[i] for i in random_frames(len(pool), select, draw)], pretrained, steps, settings)
                       for draw in range(settings.draws)],
        }
    measured, target = results["curve"]["pretrained"][str(select)]["iou"], settings.goal * results["baseline"]["iou"]
    results["goal"] = {"target": round(target, 4), "measured": measured, "met": measured >= target}
    results["imagenet"] = "not measured: no ImageNet weights file on this machine, and nothing is downloaded"
    results["minutes"] = round((time.perf_counter() - start) / 60, 1)  # of this invocation (cached runs: none)
    # What the fine-tunes took when they ran, cached or not: the figure a user planning the run needs.
    results["fine_tune_minutes"] = round(sum(run["minutes"] for run in _fine_tunes(results)), 1)
    write_json(out / "few_shot.json", results)
    atomic_write_text(out / "few_shot.md", tables(results, settings))
    plot(results, out / "few_shot.png", settings, site.realism)
    return results


# --- the report ---------------------------------------------------------------------------------------------------

CURVE_HEADER = ("annotated frames", "from the synthetic pretraining: IoU / pixel accuracy", "from scratch",
                "pretrained / scratch on all")


def curve_rows(results: dict) -> list[list[str]]:
    """The curve as rows of CURVE_HEADER: the pretrained network as is, each count, and the baseline."""
    curve, base = results["curve"], results["baseline"]
    rows = [["0 (pretrained network as is)", _cell(results["zero_shot"]), "", _ratio(results["zero_shot"], base)]]
    for n in results["counts"]:
        pre, scratch = curve["pretrained"][str(n)], curve["scratch"][str(n)]
        rows.append([str(n), _cell(pre), _cell(scratch), _ratio(pre, base)])
    rows.append([f"all {results['pool']} pool frames (from scratch, {base['steps']} steps)", "", _cell(base), "1x"])
    return rows


def goal_sentence(results: dict, settings: FewShotSettings) -> str:
    met = results["goal"]
    return (f"Goal: {settings.select} frames from the pretraining >= {settings.goal}x scratch on all frames "
            f"({settings.goal} x {results['baseline']['iou']:.3f} = {met['target']:.3f}): {met['measured']:.3f}, "
            f"{'met' if met['met'] else 'not met'}.")


def tables(results: dict, settings: FewShotSettings) -> str:
    """Markdown: the curve, pre-annotate's selection against random frames (when measured) and the goal."""
    lines = [_markdown_row(CURVE_HEADER), "|---|---|---|---|", *map(_markdown_row, curve_rows(results)),
             _markdown_row(["ImageNet weights", "not measured (no weights file here; nothing is downloaded)", "", ""])]
    if "selection" in results:
        sel, select = results["selection"], settings.select
        spread_evenly = results["curve"]["pretrained"][str(select)]
        randoms = [r["iou"] for r in sel["random"]]
        lines += ["", f"| {select} frames, fine-tuned from the pretraining | test IoU | pixel accuracy |",
                  "|---|---|---|",
                  f"| pre-annotate's selection (least sure of each of {select} runs) | {sel['selected']['iou']:.3f} | "
                  f"{sel['selected']['pixel_accuracy']:.1%} |",
                  f"| random frames, {len(randoms)} draws: mean (min - max) | {np.mean(randoms):.3f} "
                  f"({min(randoms):.3f} - {max(randoms):.3f}) | "
                  f"{np.mean([r['pixel_accuracy'] for r in sel['random']]):.1%} |",
                  f"| spread evenly (the curve's row) | {spread_evenly['iou']:.3f} | "
                  f"{spread_evenly['pixel_accuracy']:.1%} |"]
    lines += ["", goal_sentence(results, settings)]
    return "\n".join(lines) + "\n"


def _markdown_row(cells: Sequence[str]) -> str:
    return "|" + "|".join(f" {cell} " if cell else " " for cell in cells) + "|"


def _ratio(scores: dict, base: dict) -> str:
    return f"{scores['iou'] / base['iou']:.3f}x" if base["iou"] else "n/a"


def _cell(scores: dict) -> str:
    return f"{scores['iou']:.3f} / {scores['pixel_accuracy']:.1%}"


def _fine_tunes(results: dict) -> list[dict]:
    curve = [scores for init in results["curve"].values() for scores in init.values()]
    selection = results.get("selection", {})
    return [*curve, results["baseline"], *([selection["selected"], *selection["random"]] if selection else [])]


def plot(results: dict, path: Path, settings: FewShotSettings, realism: str) -> Path:
    plt = pyplot()
    figure, axes = plt.subplots(figsize=(6.4, 5.0))
    base = results["baseline"]["iou"]
    counts = results["counts"]
    for init, style in (("pretrained", "o-"), ("scratch", "s--")):
        axes.plot(counts, [results["curve"][init][str(n)]["iou"] for n in counts], style,
                  label="from the synthetic pretraining" if init == "pretrained" else "from scratch")
    axes.axhline(base, color="grey", lw=1, label=f"scratch on all {results['pool']} pool frames")
    axes.axhline(settings.goal * base, color="grey", lw=1, ls=":", label=f"goal: {settings.goal}x that")
    axes.axhline(results["zero_shot"]["iou"], color="C0", lw=1, ls="-.", label="pretrained, no fine-tuning")
    axes.set_xscale("log")
    axes.set_xticks(counts, [str(n) for n in counts])
    axes.minorticks_off()  # a log axis labels its minor ticks (6x10^0, ...) beside the counts otherwise
    axes.set_xlabel("annotated frames (refined rough polygons)")
    axes.set_ylabel(f"test IoU, unseen `{results['site']}` ({realism})")
    axes.set_title(f"Fine-tuning for {results['steps']} steps on N frames")
    axes.grid(alpha=0.3)
    # Below the axes: inside, it hides the points of one curve or the other, whichever the data put there.
    axes.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.18), ncol=2)
    figure.tight_layout()
    return write_figure(path, figure)
