"""`vinetrain demo`: the whole pipeline on the built-in synthetic vineyard, ending with our figures beside the paper's.

OUT/synth/            vinetrain synth (the training sites and the test site, three camera orientations)
OUT/annotate/         refined/SITE/ (annotate-refine of each training site's rough VIA polygons) and rough/SITE/
                      (the same polygons unrefined, to measure what refinement gains)
OUT/dataset/          data/ (build-dataset, the test site held out with its true masks) and sources/ (links)
OUT/train/            run/ (vinetrain train with configs/train_demo.yaml)
OUT/evaluate/         vinetrain evaluate on the held-out site (metrics.json, best and worst overlays)
OUT/few_shot/         the few-shot curve on the held-out site, from the trained network and from scratch
                      (few_shot.json, few_shot.md, few_shot.png; vinetrain.experiments.few_shot)
OUT/real_rows/        with `real`: the network on real labelled frames, as it is and fine-tuned on a few of them
                      (real_rows.json, real_rows.md; vinetrain.experiments.real_rows)
OUT/prune/            vinetrain prune (structured, ratio 0.3, fine-tuned)
OUT/export/           vinetrain export: fp32, fp16 (weights mode), int8, pruned fp32 and fp16
OUT/bench/            vinetrain bench of the exports (rows.json, table.md, plot.png)
OUT/control/          vinetrain control-eval on the held-out site (Table II)
OUT/simulate/         vinetrain simulate on straight and curved rows (JSON and path plots)
OUT/layouts/          the closed loop per row layout x controller x world, network and true masks (table.md)
OUT/vegindex/         vinetrain vegindex on a few frames of the held-out site
OUT/results.json      every stage's key figures (vinetrain.demo.results);  OUT/report.html  the report, self-contained

A re-run reuses every stage whose settings and inputs are unchanged (vinetrain.demo.cache) and redoes the others
(`overwrite` redoes all). A failing stage is named with its error, and the stages before it stay as they are.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.table import Table

from vinetrain.control.spc import Controller
from vinetrain.core import paper
from vinetrain.core.config import at_least, check_choices, find_config, setting
from vinetrain.core.errors import VinetrainError
from vinetrain.core.io import check_outputs, read_json, write_json
from vinetrain.core.run import RunOptions
from vinetrain.demo.cache import RECORD, Stages, refuse_foreign
from vinetrain.demo.report import REPORT_TITLE, summary_rows, write_report
from vinetrain.demo.results import DemoResults, PaperFigures, dump
from vinetrain.experiments.few_shot import FewShotSettings
from vinetrain.synth import SynthConfig
from vinetrain.world.field import Realism

PAPER_FIGURES = PaperFigures(iou=0.62, pixel_accuracy=0.927,
                             precision_at_iou={"0.4": 0.968, "0.5": 0.858, "0.6": 0.628, "0.7": 0.24})


@dataclass(frozen=True)
class DemoConfig:
    train_site: list[str] = setting(factory=lambda: ["grugliasco"], help="Synthetic site(s) to annotate, refine "
                                    "and train on.")
    companion_sites: int = setting(3, "Random sites drawn from the first training site's name (SITE2, SITE3, ...) "
                                   "trained on too: canopy seen in more than one vineyard's colours and light "
                                   "holds better on an unseen site (0: the named sites alone).")
    test_site: str = setting("baone", "Synthetic site held out for testing (with its true masks).")
    frames: int = setting(SynthConfig.frames, "Frames per site and camera orientation.")
    seed: int = setting(SynthConfig.seed, "Seed of the synthetic worlds and of the data split.")
    width: int = setting(SynthConfig.width, "Frame width of the synthetic footage.")
    height: int = setting(SynthConfig.height, "Frame height of the synthetic footage.")
    workers: int = setting(2, "Processes for rendering, refinement and data-set building.")
    train_config: str = setting("train_demo", "Training config: a YAML file or a bundled config's name.")
    epochs: int | None = setting(None, "Maximum training epochs (unset: the training config's).")
    finetune_epochs: int = setting(3, "Fine-tuning epochs after pruning.")
    bench_seconds: float = setting(3.0, "Seconds each benchmark row runs.")
    sim_trials: int = setting(1, "Closed-loop trials per world and seed.")
    sim_seeds: int = setting(10, "Seeds of the closed loop (worlds, starts, noise): its MAE is the mean +- std "
                             "over them, since one seed's figure moves with the seed (docs/controller.md).")
    sim_row_length: float = setting(20.0, "Metres driven in each closed-loop trial.")
    layout_row_length: float = setting(10.0, "Metres driven in each trial of the layout table (every layout x "
                                       "controller x world, one trial each, with the network and true masks).")
    realism: Realism = setting(
        "field", "How the synthetic vineyard looks, for every stage: field (what footage has: leaves, sun and "
        "shadows, exposure, weeds, RealSense-like depth; docs/synthetic.md), photo (field with real rows' camera, "
        "lens and growth stages; docs/real_rows.md) or clean (the evenly lit world of the figures before "
        "2026-12-16).")
    controller: Controller = setting("spc", "Steering law of the control and closed-loop stages "
                                     "(docs/controller.md).")
    few_shot_counts: list[int] = setting(factory=lambda: [5, 10, 20], help="Annotated frames of the test site the "
                                         "trained network is fine-tuned on, increasing: the few-shot curve (each "
                                         "also from scratch).")
    few_shot_steps: int = setting(50, "Optimizer steps of each few-shot fine-tune (whole epochs of 200 images, so "
                                  "a multiple of 25 in batches of 8); the baseline, from scratch on all the test "
                                  "site's pool frames, runs 3x as many.")

    real: str | None = setting(None, "A folder of real labelled frames (images/, masks/, ignore/ where needed): "
                               "the trained network is scored on them and fine-tuned on real_frames of them, "
                               "scored on the others (the real_rows stage, docs/real_rows.md); unset: no such "
                               "stage.")
    real_frames: int = setting(5, "Real frames the real_rows stage fine-tunes on (spread over the folder's name "
                               "order); the others are scored.")

    def __post_init__(self) -> None:
        check_choices("demo", self)
        if not self.train_site or not all(self.train_site) or not self.test_site:
            raise VinetrainError(f"demo: empty site name in train_site {self.train_site!r} / test_site "
                                 f"{self.test_site!r}")
        if self.test_site in self.train_sites:
            raise VinetrainError(f"demo: the test site {self.test_site!r} is one of the training sites "
                                 f"({', '.join(self.train_sites)}): the demo tests on a site it did not train on")
        if len(set(self.train_sites)) != len(self.train_sites):
            raise VinetrainError(f"demo: train_site {self.train_site!r} names a site twice")
        # The sizes and the seed are checked by SynthConfig when the demo builds it.
        at_least("demo", "real_frames", self.real_frames, 1)
        if self.real is not None and not (Path(self.real) / "masks").is_dir():
            raise VinetrainError(f"demo: real = {self.real!r}: no masks/ folder there (a folder of real labelled "
                                 "frames holds images/ and masks/)")
        for name in ("workers", "finetune_epochs", "companion_sites"):
            at_least("demo", name, getattr(self, name), 0)
        at_least("demo", "sim_trials", self.sim_trials, 1)
        at_least("demo", "sim_seeds", self.sim_seeds, 1)
        at_least("demo", "bench_seconds", self.bench_seconds, 0.0)
        if self.epochs is not None:
            at_least("demo", "epochs", self.epochs, 1)
        self.few_shot_settings(batch=1)  # its checks, before any stage runs; the stage's batch is the training config's

    @classmethod
    def quick(cls, **changes: Any) -> DemoConfig:
        """Tiny sizes that still run every stage (a test, or a first look)."""
        tiny = {"frames": 2, "width": 160, "height": 120, "workers": 1, "epochs": 1, "finetune_epochs": 1,
                "bench_seconds": 0.0, "sim_trials": 1, "sim_seeds": 1, "sim_row_length": 3.0,
                "layout_row_length": 1.0, "few_shot_counts": [2], "few_shot_steps": 1}
        return cls(**{**tiny, **changes})

    @property
    def train_sites(self) -> list[str]:
        return [*self.train_site, *(f"{self.train_site[0]}{k}" for k in range(2, 2 + self.companion_sites))]

    @property
    def is_quick(self) -> bool:
        return self.bench_seconds == 0.0

    def few_shot_settings(self, batch: int) -> FewShotSettings:
        """The few_shot stage's settings, for fine-tunes in batches of `batch`. The drive's last quarter is the
        test block and a twentieth the gap (40 frames: 10 and 2, as scripts/few_shot.py); an epoch is 200 images
        or, when fewer, the images of the steps (a quick demo's one step); the goal is checked at the count
        nearest to the issue's 10 frames; pre-annotate's selection is not measured. The fine-tunes run one after
        the other, so each takes the cores free before its epochs."""
        counts = self.few_shot_counts
        at_least("demo", "few_shot_steps", self.few_shot_steps, 1)
        return FewShotSettings(counts=counts, select=min(counts, key=lambda n: abs(n - FewShotSettings.select),
                                                          default=FewShotSettings.select),
                               draws=0, steps=self.few_shot_steps, baseline_steps=3 * self.few_shot_steps,
                               test_block=max(1, self.frames // 4), gap=self.frames // 20,
                               epoch_images=min(FewShotSettings.epoch_images, self.few_shot_steps * batch),
                               recipe=self.train_config, threads=0)


def demo(out: str | Path, config: DemoConfig | None = None, run: RunOptions | None = None) -> DemoResults:
    """Run every stage into `out` (one sub-folder per stage, see the module doc); returns the results. Of the run
    options, `overwrite` redoes every stage and `console` gets the report; the device is each stage's own (the
    CPU for the figures of the benchmark, the controller and the closed loop)."""
    out, config, run = Path(out), config or DemoConfig(), run or RunOptions()
    console = run.console
    if out.exists() and not out.is_dir():
        raise VinetrainError(f"{out}: exists and is not a folder")
    _refuse_foreign_files(out)
    stages = run_stages(out, config, run.overwrite, console)
    results = DemoResults(train_site=", ".join(config.train_sites), test_site=config.test_site,
                          config=dataclasses.asdict(config), **stages.results, seconds_per_stage=stages.seconds,
                          paper=PAPER_FIGURES)
    write_json(out / "results.json", dump(results))
    report = write_report(out, results)
    print_results(results, console)
    console.print(f"report: {report}")
    return results


def run_stages(out: Path, config: DemoConfig, overwrite: bool, console: Console, last: str = "vegindex") -> Stages:
    """Run (or reuse) the stages up to and including `last`; returns them, their results (of the types of
    vinetrain.demo.results) by stage name in `results` and their seconds in `seconds`, without report or summary.

    scripts/site_pairs.py stops after "evaluate" to measure segmentation on many pairs of sites.
    """
    names = [stage.__name__.lstrip("_") for stage in _STAGES]
    if last not in names:
        raise VinetrainError(f"demo: no stage {last!r}; the stages are {', '.join(names)}")
    train_config = find_config(config.train_config)
    run = names[: names.index(last) + 1]
    # overwrite=True: whether a stage folder of the demo's own is redone is the reuse check's to say (or
    # --overwrite's); here, an input inside one is refused, and refuse_foreign refuses one of the user's.
    folders = {f"the {name} stage": out / name for name in run}
    refuse_foreign(folders.values())
    inputs = [train_config, *([Path(config.real)] if config.real is not None else [])]
    check_outputs(folders, inputs, overwrite=True, folders=folders, marker=RECORD)
    stages = Stages(out, overwrite, console)
    for stage in _STAGES[: len(run)]:
        stage(stages, config, out, train_config)
    return stages


def _refuse_foreign_files(out: Path) -> None:
    """results.json and report.html are rewritten by every run: refused when they are not the demo's own."""
    results, report = out / "results.json", out / "report.html"
    check_outputs({"results": results, "report": report}, [], overwrite=True)
    if results.is_file() and not _is_demo_results(results):
        raise VinetrainError(f"{results}: not the results of a demo, which would replace it; move it or choose "
                             "another --out")
    if report.is_file() and REPORT_TITLE not in report.read_text(errors="replace"):
        raise VinetrainError(f"{report}: not a demo report, which would replace it; move it or choose another --out")


def _is_demo_results(path: Path) -> bool:
    try:
        data = read_json(path)
    except VinetrainError:  # not JSON: not the demo's
        return False
    return isinstance(data, dict) and "seconds_per_stage" in data


# --- the stages ----------------------------------------------------------------------------------------------

def _synth(stages: Stages, config: DemoConfig, out: Path, _: Path) -> None:
    from vinetrain.core.run import RunOptions
    from vinetrain.synth import synth

    settings = SynthConfig(sites=[*config.train_sites, config.test_site], frames=config.frames, seed=config.seed,
                           width=config.width, height=config.height, realism=config.realism,
                           workers=config.workers)
    def work(folder: Path) -> dict[str, Any]:
        synth(folder, settings, RunOptions(overwrite=True))
        return {"sites": settings.sites, "frames_per_site": 3 * settings.frames}

    stages.run("synth", dataclasses.asdict(settings), (), work)


def _annotate(stages: Stages, config: DemoConfig, out: Path, _: Path) -> None:
    from vinetrain.annotations.annotate import annotate_refine
    from vinetrain.annotations.refine import RefineSettings
    from vinetrain.annotations.settings import AnnotateSettings
    from vinetrain.core.metrics import mean_mask_iou
    from vinetrain.core.run import RunOptions

    again = RunOptions(overwrite=True)

    def work(folder: Path) -> dict[str, Any]:
        rough_iou, refined_iou, images = 0.0, 0.0, 0
        for name in config.train_sites:
            site = out / "synth" / name
            rows = annotate_refine(site / "via.json", site / "images", folder / "refined" / name,
                                   AnnotateSettings(workers=config.workers), again)
            # The unrefined polygons too, only to measure what refinement gains against the synthetic truth.
            annotate_refine(site / "via.json", site / "images", folder / "rough" / name,
                            AnnotateSettings(refine=False), again)
            masks = [row["mask"] for row in rows]
            rough_iou += mean_mask_iou(folder / "rough" / name, site / "masks", masks) * len(rows)
            refined_iou += mean_mask_iou(folder / "refined" / name, site / "masks", masks) * len(rows)
            images += len(rows)
        return {"rough": rough_iou / images, "refined": refined_iou / images, "images": images}

    # The refinement defaults are part of the fingerprint: a change of them redoes the masks.
    stages.run("annotate", {"workers": config.workers, "refine": asdict(RefineSettings())}, ("synth",), work)


def _dataset(stages: Stages, config: DemoConfig, out: Path, _: Path) -> None:
    from vinetrain.core.run import RunOptions
    from vinetrain.dataset.build import DatasetSettings, build_dataset

    synth_root = out / "synth"

    def work(folder: Path) -> dict[str, Any]:
        sources = [_link_source(folder / "sources" / name, synth_root / name, out / "annotate" / "refined" / name)
                   for name in config.train_sites]
        chosen = DatasetSettings(test_site=config.test_site, seed=config.seed, workers=config.workers)
        samples = build_dataset([*sources, synth_root / config.test_site], folder / "data", chosen,
                                RunOptions(overwrite=True))
        return {split: sum(s.split == split for s in samples) for split in ("train", "val", "test")}

    stages.run("dataset", {"seed": config.seed}, ("synth", "annotate"), work)


def _train(stages: Stages, config: DemoConfig, out: Path, train_config: Path) -> None:
    from vinetrain.core.config import load_config
    from vinetrain.core.run import RunOptions
    from vinetrain.train.config import TrainConfig
    from vinetrain.train.loop import train

    def work(folder: Path) -> dict[str, Any]:
        result = train(out / "dataset" / "data", folder / "run",
                       load_config(TrainConfig, train_config, {"epochs": config.epochs}), RunOptions(overwrite=True),
                       on_interrupt="run the demo again to redo the train stage")
        network = load_config(TrainConfig, train_config).model
        return {"model": network, "epochs": result.epochs, "best_epoch": result.best_epoch, "stopped": result.stopped,
                "images_per_second": result.images_per_s, "best": str(result.best)}

    stages.run("train", {"config": train_config.read_text(), "epochs": config.epochs}, ("dataset",), work)


def _evaluate(stages: Stages, config: DemoConfig, out: Path, _: Path) -> None:
    from vinetrain.core.run import RunOptions
    from vinetrain.evaluate import EvaluateSettings, evaluate

    # The stage runs with the command's defaults (the test split); its code is in the fingerprint too (Stages.run).
    stages.run("evaluate", asdict(EvaluateSettings()), ("train",),
               lambda folder: evaluate(out / "train" / "run" / "best.pt", out / "dataset" / "data",
                                       run=RunOptions(overwrite=True), out=folder).metrics)  # the stage's own folder


def _few_shot(stages: Stages, config: DemoConfig, out: Path, train_config: Path) -> None:
    from vinetrain.annotations.refine import RefineSettings
    from vinetrain.core.config import load_config
    from vinetrain.experiments.few_shot import few_shot
    from vinetrain.train.config import TrainConfig

    # The demo's network, trained on the training sites, stands in for `vinetrain pretrain`'s; the held-out
    # site, which it has not seen, is the site a user would annotate a few frames of.
    settings = config.few_shot_settings(load_config(TrainConfig, train_config).batch_size)

    def work(folder: Path) -> dict[str, Any]:
        results = few_shot(out / "synth" / config.test_site, folder, out / "train" / "run" / "best.pt", settings,
                           config.workers, stages.console)
        return {**results, "settings": asdict(settings)}

    # The refinement defaults are part of the fingerprint, as in the annotate stage.
    fingerprint = {"settings": asdict(settings), "refine": asdict(RefineSettings())}
    stages.run("few_shot", fingerprint, ("synth", "train"), work)


def _real_rows(stages: Stages, config: DemoConfig, out: Path, train_config: Path) -> None:
    """The few-shot curve's real-frame variant, when real frames are given: the demo's network (synthetic sites
    only) on them as it is, and fine-tuned on a few of them as the few_shot stage fine-tunes."""
    real = config.real
    if real is None:
        return
    from vinetrain.core.config import load_config
    from vinetrain.experiments.real_rows import real_rows
    from vinetrain.train.config import TrainConfig

    settings = config.few_shot_settings(load_config(TrainConfig, train_config).batch_size)

    def work(folder: Path) -> dict[str, Any]:
        return real_rows(real, folder, out / "train" / "run" / "best.pt", [config.real_frames], settings)

    stages.run("real_rows", {"settings": asdict(settings), "real": str(Path(real).resolve()),
                             "frames": config.real_frames}, ("train",), work)


def _prune(stages: Stages, config: DemoConfig, out: Path, _: Path) -> None:
    from vinetrain.core.run import RunOptions
    from vinetrain.evaluate import evaluate
    from vinetrain.prune.pruner import PruneSettings, prune

    def work(folder: Path) -> dict[str, Any]:
        settings = PruneSettings(ratio=0.3, finetune_epochs=config.finetune_epochs,
                                 latency_runs=10 if config.is_quick else 100)
        folder.mkdir(parents=True, exist_ok=True)
        result = prune(out / "train" / "run" / "best.pt", folder / "pruned.pt", settings, out / "dataset" / "data",
                       RunOptions(overwrite=True))
        test = evaluate(result.path, out / "dataset" / "data", out=folder / "evaluate").metrics
        return {**result.report, "test_iou": test["iou"], "test_pixel_accuracy": test["pixel_accuracy"]}

    stages.run("prune", {"finetune_epochs": config.finetune_epochs}, ("train",), work)


EXPORTS: dict[str, tuple[str, dict[str, Any]]] = {  # file name -> (source stage, ExportSettings keywords)
    "fp32.onnx": ("train", {}),
    "fp16.onnx": ("train", {"fp16": True, "fp16_mode": "weights"}),
    "int8.onnx": ("train", {"int8": True}),
    "pruned_fp32.onnx": ("prune", {}),
    "pruned_fp16.onnx": ("prune", {"fp16": True, "fp16_mode": "weights"}),
}


def _export(stages: Stages, config: DemoConfig, out: Path, _: Path) -> None:
    from vinetrain.core.run import RunOptions
    from vinetrain.evaluate import EvaluateSettings, evaluate
    from vinetrain.export.exporter import ExportSettings, export

    sources = {"train": out / "train" / "run" / "best.pt", "prune": out / "prune" / "pruned.pt"}

    def work(folder: Path) -> dict[str, Any]:
        folder.mkdir(parents=True, exist_ok=True)
        results = {}
        for name, (source, keywords) in EXPORTS.items():
            exported = export(sources[source], folder / name, out / "dataset" / "data", ExportSettings(**keywords),
                              RunOptions(overwrite=True))
            test = evaluate(exported.path, out / "dataset" / "data", EvaluateSettings(overlays=0),
                            out=folder / f"eval-{exported.path.stem}").metrics
            results[name] = {"size_mb": exported.size_mb, "parity": exported.parity.as_dict(), "test_iou": test["iou"]}
            stages.console.print(f"{name}: {exported.size_mb:.2f} MB; {exported.parity.summary()}")
        return results

    stages.run("export", {"exports": EXPORTS}, ("train", "prune"), work)


def _bench(stages: Stages, config: DemoConfig, out: Path, _: Path) -> None:
    from vinetrain.bench import table
    from vinetrain.bench.run import BenchSettings, bench

    def work(folder: Path) -> dict[str, Any]:
        settings = BenchSettings(providers=["cpu"], runs=10 if config.is_quick else 200,
                                 warmup=2 if config.is_quick else 20, min_seconds=config.bench_seconds)
        rows = [row.as_dict() for row in bench([out / "export" / name for name in EXPORTS], settings,
                                               RunOptions("cpu", console=stages.console),
                                               torch_checkpoint=out / "train" / "run" / "best.pt")]
        table.write_rows(folder / "rows.json", rows)
        table.write_markdown(folder / "table.md", rows, compare_paper=True)
        table.plot(folder / "plot.png", rows, compare_paper=True)
        return {"rows": rows}

    stages.run("bench", {"seconds": config.bench_seconds, "quick": config.is_quick}, ("export",), work)


def _control(stages: Stages, config: DemoConfig, out: Path, _: Path) -> None:
    from vinetrain.control.run.table2 import control_eval, markdown
    from vinetrain.control.settings import SPCSettings
    from vinetrain.core.io import atomic_write_text

    def work(folder: Path) -> dict[str, Any]:
        results = control_eval(out / "export" / "fp32.onnx", out / "synth" / config.test_site,
                               folder / "table2.json", SPCSettings(controller=config.controller), RunOptions("cpu"))
        atomic_write_text(folder / "table2.md", markdown(results))
        return results

    stages.run("control", {"controller": config.controller}, ("export",), work)


def _simulate(stages: Stages, config: DemoConfig, out: Path, _: Path) -> None:
    from vinetrain.runtime.predictor import ModelSpec
    from vinetrain.sim.loop import SimConfig, simulate_all
    from vinetrain.sim.plot import plot_paths

    def work(folder: Path) -> dict[str, Any]:
        model = ModelSpec(out / "export" / "fp32.onnx", "cpu")
        runs = {(world, name): (spec, SimConfig(world=world, trials=config.sim_trials, seeds=config.sim_seeds,
                                                row_length=config.sim_row_length, site=config.test_site,
                                                seed=config.seed, realism=config.realism,
                                                controller=config.controller))
                for world in ("straight", "curved") for name, spec in (("model", model), ("oracle", None))}
        results = {}
        for (world, name), result in zip(runs, simulate_all(list(runs.values()), config.workers), strict=True):
            results[f"{world}_{name}"] = result.summary()
            write_json(folder / f"{world}_{name}.json", result.summary())
            plot_paths(result, folder / f"{world}_{name}.png")
        return results

    fingerprint = {"trials": config.sim_trials, "seeds": config.sim_seeds, "row_length": config.sim_row_length,
                   "realism": config.realism, "controller": config.controller}
    stages.run("simulate", fingerprint, ("export",), work)


def _layouts(stages: Stages, config: DemoConfig, out: Path, _: Path) -> None:
    from vinetrain.core.io import atomic_write_text
    from vinetrain.runtime.predictor import ModelSpec
    from vinetrain.sim.loop import SimConfig
    from vinetrain.sim.matrix import closed_loop_matrix, markdown

    def work(folder: Path) -> dict[str, Any]:
        base = SimConfig(trials=1, seeds=1, row_length=config.layout_row_length, site=config.test_site,
                         seed=config.seed, realism=config.realism)
        rows = closed_loop_matrix(ModelSpec(out / "export" / "fp32.onnx", "cpu"), base, workers=config.workers)
        atomic_write_text(folder / "table.md", markdown(rows))
        return {"rows": rows}

    stages.run("layouts", {"row_length": config.layout_row_length, "realism": config.realism}, ("export",), work)


def _vegindex(stages: Stages, config: DemoConfig, out: Path, _: Path) -> None:
    from vinetrain.core.run import RunOptions
    from vinetrain.vegindex import VegindexSettings, vegindex

    def work(folder: Path) -> dict[str, Any]:
        images = out / "synth" / config.test_site / "images"
        picks = sorted(p.name for p in images.iterdir())[:: max(1, config.frames)][:3]
        return {"rows": vegindex(out / "export" / "fp32.onnx", images, folder, VegindexSettings(),
                                 RunOptions("cpu", overwrite=True), only=picks)}

    stages.run("vegindex", asdict(VegindexSettings()), ("export",), work)  # the command's default index


_STAGES = (_synth, _annotate, _dataset, _train, _evaluate, _few_shot, _real_rows, _prune, _export, _bench, _control,
           _simulate, _layouts, _vegindex)


def _link_source(source: Path, synth_site: Path, masks: Path) -> Path:
    """A build-dataset source of the synthetic images with the refined masks, by relative links (no copies)."""
    if source.exists():
        shutil.rmtree(source)
    source.mkdir(parents=True)
    for name, target in (
        ("images", synth_site / "images"),
        ("masks", masks),
        ("manifest.csv", synth_site / "manifest.csv"),
    ):
        (source / name).symlink_to(os.path.relpath(target, source))
    return source


# --- the summary -------------------------------------------------------------------------------------------------

def print_results(results: DemoResults, console: Console) -> None:
    table = Table(title=f"trained on {results.train_site}, tested on the unseen {results.test_site} "
                        f"(threshold {paper.SEG_THRESHOLD})")
    table.add_column("figure")
    table.add_column("vinetrain (synthetic)", justify="right")
    table.add_column("paper (real vineyards)", justify="right")
    for row in summary_rows(results):
        table.add_row(*row)
    console.print(table)
