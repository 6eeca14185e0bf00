"""OUT/report.html of `vinetrain demo`: one self-contained page (images as data URIs, no network) to send around.

Sections: the summary table (ours beside the paper's), training curves, segmentation overlays of the best and
worst test frames, the few-shot curve (how few annotated frames of the unseen site a fine-tune needs), the export
sizes and the latency/size chart (Table I), Table II, the closed-loop paths against the midline (like the paper's
Fig. 4/5), the closed loop per row layout and controller, and vegetation maps.
Each figure has a one-line caption saying what it shows and what the paper reported. On load, a small script
counts the images that decoded and writes the count into the page (`data-images-loaded` on <body>), which the
report's browser test reads.
"""

from __future__ import annotations

import base64
import html
from pathlib import Path

from vinetrain.core import paper
from vinetrain.core.io import atomic_write_text
from vinetrain.demo.results import DemoResults, LoopSummary, dump
from vinetrain.experiments.few_shot import CURVE_HEADER, FewShotSettings, curve_rows, goal_sentence

REPORT_TITLE = "vinetrain demo report"  # also how a re-run tells its own report.html from a file of the user's

STYLE = """
body { font-family: system-ui, sans-serif; max-width: 1100px; margin: 2em auto; color: #222; line-height: 1.4; }
h1 { font-size: 1.6em; } h2 { font-size: 1.25em; margin-top: 2em; border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; margin: 1em 0; font-size: 0.9em; }
td, th { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: right; }
td:first-child, th:first-child { text-align: left; }
figure { margin: 1em 0; } figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.9em; color: #555; }
.grid { display: flex; flex-wrap: wrap; gap: 1em; } .grid figure { flex: 1 1 300px; }
"""

COUNT_IMAGES = """
window.addEventListener("load", function () {
  var images = document.images, loaded = 0;
  for (var i = 0; i < images.length; i++) { if (images[i].complete && images[i].naturalWidth > 0) loaded++; }
  document.body.setAttribute("data-images-loaded", loaded + "/" + images.length);
});
"""


def data_uri(path: Path) -> str:
    return "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode("ascii")


def figure(path: Path, caption: str) -> str:
    if not path.is_file():
        return f"<p><em>missing: {html.escape(str(path.name))}</em></p>"
    return (f'<figure><img src="{data_uri(path)}" alt="{html.escape(path.stem)}">'
            f"<figcaption>{html.escape(caption)}</figcaption></figure>")


def table(header: list[str], rows: list[list[str]]) -> str:
    head = "".join(f"<th>{html.escape(cell)}</th>" for cell in header)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(str(cell))}</td>" for cell in row) + "</tr>" for row in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


def _overlays(out: Path) -> str:
    pictures = sorted((out / "evaluate").glob("best*.png")) + sorted((out / "evaluate").glob("worst*.png"))
    return '<div class="grid">' + "".join(
        figure(p, f"{p.stem.split('_')[0]}: left the frame, right green = canopy found, red = false canopy, blue = "
                  "missed canopy") for p in pictures) + "</div>"


def _exports(results: DemoResults) -> str:
    rows = [[name, f"{entry.size_mb:.2f}", f"{entry.parity['max_abs_diff']:.1e}", f"{entry.parity['mask_iou']:.4f}",
             "n/a" if entry.test_iou is None else f"{entry.test_iou:.3f}"]
            for name, entry in results.export.items()]
    return table(["file", "MB", "max |p - p_torch|", "mask IoU vs PyTorch", "test IoU"], rows)


def _table2(results: DemoResults) -> str:
    def pair(mean: float | None, std: float | None, digits: int) -> str:
        return "n/a" if mean is None else f"{mean:.{digits}f} / {std:.{digits}f}"

    rows = [[name, pair(row.abscissa_mean, row.abscissa_std, 2), pair(row.v_x_mean, row.v_x_std, 4),
             pair(row.w_z_mean, row.w_z_std, 4), f"{100 * row.fault_rate:.2f}"]
            for name, row in results.control.items()]
    return table(["class", "abscissa", "v_x [m/s]", "w_z [rad/s]", "fault rate [%]"], rows)


def _mae(summary: LoopSummary) -> str:
    """MAE in metres, with its std over seeds when there are several."""
    std = summary.mae_std_m
    return f"{summary.mae_m:.4f}" + (f" +- {std:.4f} over {len(summary.seeds)} seeds" if std is not None else "")


def _layouts(results: DemoResults) -> str:
    rows = [[row.layout, row.controller, row.world, row.masks, f"{row.mae_m:.3f}", f"{row.completed}/{row.trials}",
             f"{row.fault_rate:.1%}"] for row in results.layouts.rows]
    return table(["layout", "controller", "world", "masks", "MAE (m)", "completed", "fault rate"], rows)


def _few_shot(out: Path, results: DemoResults) -> str:
    curve = results.few_shot
    settings = FewShotSettings(**curve.settings)
    # vinetrain.experiments.few_shot lays out the curve from its few_shot.json form.
    record = dump(curve)
    return "".join([
        f"<p>Test IoU on the unseen {html.escape(curve.site)} after {curve.steps} fine-tuning steps on N of its "
        f"frames (rough polygons refined, spread over the {curve.pool} frames of its drives before the test "
        "blocks), and from scratch on the same frames. Here the demo's own network, trained on the training "
        "sites, stands in for the synthetic pretraining of <code>vinetrain pretrain</code> (96 random sites); the "
        "curve measured with that pretraining is in docs/results.md.</p>",
        figure(out / "few_shot" / "few_shot.png", f"Test IoU after {curve.steps} steps on N frames, from the "
               f"demo's network and from scratch; grey: scratch on all {curve.pool} pool frames "
               f"({curve.baseline['steps']} steps) and {settings.goal}x that."),
        table(list(CURVE_HEADER), curve_rows(record)),
        f"<p>{html.escape(goal_sentence(record, settings))}</p>",
    ])


def _real_rows(results: DemoResults) -> str:
    """The real-frame variant of the curve, when the demo was given real frames (`real`)."""
    real = results.real_rows
    if real is None:
        return ""
    rows = [["as trained (synthetic only)", f"all {real.frames}", f"{real.zero_shot['iou']:.3f}"]]
    for n, run in real.fine_tuned.items():
        others = f"the other {len(run.scored_on)}"
        rows += [["as trained (synthetic only)", others, f"{run.pretrained_on_these['iou']:.3f}"],
                 [f"fine-tuned on {n} real frames", others, f"{run.fine_tuned['iou']:.3f}"]]
    return "".join([
        "<h2>Real rows</h2>",
        f"<p>The network on the real labelled frames of {html.escape(real.folder)}: as trained on synthetic "
        "sites only, and fine-tuned on a few of them (spread over their name order), scored on the others "
        "(docs/real_rows.md).</p>",
        table(["network", "real frames scored", "IoU"], rows),
    ])


def summary_rows(results: DemoResults) -> list[tuple[str, str, str]]:
    """(figure, ours, the paper's) for the terminal table and the report."""
    test, reference = results.evaluate, results.paper

    def share(value: float | None) -> str:
        return "n/a" if value is None else f"{value:.1%}"

    rows = [("test IoU (unseen site, threshold 0.9)", f"{test.iou:.3f}", f"{reference.iou:.2f}"),
            ("pixel accuracy", share(test.pixel_accuracy), share(reference.pixel_accuracy))]
    rows += [(f"precision at IoU > {key}", share(test.precision_at_iou[key]), share(value))
             for key, value in reference.precision_at_iou.items()]
    quality = results.annotate
    rows.append(("annotation IoU, rough -> refined", f"{quality.rough:.3f} -> {quality.refined:.3f}", ""))
    training = results.train
    minutes = results.seconds_per_stage["train"] / 60
    network = f"{training.model}, " if training.model is not None else ""  # absent from an older vinetrain's stage
    rows.append(("training", f"{network}{training.epochs} epochs, {minutes:.1f} min, "
                 f"{training.images_per_second:.1f} img/s", "~3 min on an RTX 2080"))
    pruned = results.prune
    rows.append(("pruned (structured 0.3): MACs, test IoU",
                 f"{pruned.after.macs / pruned.before.macs:.2f} x, {pruned.test_iou:.3f}", ""))
    sizes = {name: entry.size_mb for name, entry in results.export.items()}
    rows.append(("ONNX size FP32 / FP16 / INT8 / pruned FP16 (MB)",
                 f"{sizes['fp32.onnx']:.2f} / {sizes['fp16.onnx']:.2f} / {sizes['int8.onnx']:.2f} / "
                 f"{sizes['pruned_fp16.onnx']:.2f}", "4.2 / 2.2 (TFLite)"))
    for row in results.bench.rows:
        if row.graph_optimization == "Y" and row.latency_ms_mean is not None:
            rows.append((f"latency {row.provider} GO Y, {row.model} (ms)",
                         f"{row.latency_ms_mean:.2f} +- {row.latency_ms_std:.2f}",
                         PAPER_CPU_LATENCY if row.model == "fp32.onnx" else ""))
    for name, orientation in results.control.items():
        if orientation.abscissa_mean is not None and orientation.w_z_mean is not None:
            rows.append((f"Table II {name}: abscissa, w_z, fault rate",
                         f"{orientation.abscissa_mean:.1f}, {orientation.w_z_mean:+.3f}, {orientation.fault_rate:.1%}",
                         f"{paper.TABLE2[name]['abscissa'][0]}, {paper.TABLE2[name]['w_z'][0]}"))
    for world, paper_mae in paper.CLOSED_LOOP_MAE_M.items():
        sim, oracle = results.simulate[f"{world}_model"], results.simulate[f"{world}_oracle"]
        rows.append((f"closed loop, {world} rows: MAE (m), completed",
                     f"{_mae(sim)} ({_mae(oracle)} with true masks), {sim.completed}/{sim.trials}",
                     f"{paper_mae} (Gazebo)"))
    return rows


PAPER_CPU_LATENCY = ", ".join(f"{paper.table1_latency(device):g} ({device})" for device in ("Cortex-A76", "Cortex-A57"))


def write_report(out: Path, results: DemoResults) -> Path:
    sim = results.simulate
    sections = [
        f"<h1>vinetrain demo: trained on {html.escape(results.train_site)}, tested on the unseen "
        f"{html.escape(results.test_site)}</h1>",
        "<p>The pipeline of Aghi et al. (2021) on the built-in synthetic vineyard: synthetic RGB-D drives, rough VIA "
        "polygons refined by a Gaussian mixture, a 224x224 data set, the paper's network (as the summary's training "
        "row names it: paper-fine draws the mask at 1/4 resolution instead of 1/8) trained from scratch, "
        "pruning and export, the device benchmark, the SPC controller (Table II) and the closed loop. The synthetic "
        "vineyard is easier than real footage: the figures show that the pipeline works, not that the network beats "
        "the paper's.</p>",
        "<h2>Summary</h2>",
        table(["figure", "vinetrain (synthetic)", "paper (real vineyards)"], [list(r) for r in summary_rows(results)]),
        "<h2>Training</h2>",
        figure(out / "train" / "run" / "curves.png", "Loss and validation IoU per epoch, from no pretrained weights "
               "(the paper fine-tuned ImageNet weights for about 3 minutes on an RTX 2080)."),
        "<h2>Segmentation of the unseen site</h2>",
        _overlays(out),
        "<p>The paper reports IoU 0.62 and pixel accuracy 92.7% at threshold 0.9 on its unseen vineyard.</p>",
        "<h2>Annotate less</h2>",
        _few_shot(out, results),
        _real_rows(results),
        "<h2>Export and device benchmark (Table I)</h2>",
        _exports(results),
        figure(out / "bench" / "plot.png", "Latency and file size per benchmark row on this machine; grey: the "
               "paper's Table I (RTX 2080, Cortex-A57, Cortex-A76; FP32 4.2 MB, FP16 2.2 MB)."),
        "<h2>Controller on the test drives (Table II)</h2>",
        _table2(results),
        "<p>The paper: " + "; ".join(f"{name} {row['abscissa'][0]} px, w_z {row['w_z'][0]}"
                                     for name, row in paper.TABLE2.items()) + ".</p>",
        "<h2>Closed loop</h2>",
        '<div class="grid">',
        *(figure(out / "simulate" / f"{world}_model.png",
                 f"{world} rows with the trained network: MAE {_mae(sim[f'{world}_model'])} m to the midline "
                 f"(paper, Gazebo: {paper_mae} m).") for world, paper_mae in paper.CLOSED_LOOP_MAE_M.items()),
        "</div>",
        "<h2>Rows that close overhead</h2>",
        "<p>The closed loop on each row layout with each controller (one trial each, the trained network and the "
        "renderer's true masks): SPC needs sky between the rows, so under a pergola or between meeting crowns it "
        "faults and the robot stops; SegMin and SegMinD steer to where the canopy is thinnest (Navone et al., "
        "2023, 2024).</p>",
        _layouts(results),
        "<h2>Vegetation maps</h2>",
        '<div class="grid">',
        *(figure(p, "Vegetation index on the canopy pixels only (outliers clipped, min-max scaled), as the "
                    "paper's notebook maps (G - R) / (G + R - B).") for p in sorted((out / "vegindex").glob("*.png"))),
        "</div>",
    ]
    page = (f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>{REPORT_TITLE}</title>"
            f"<style>{STYLE}</style><script>{COUNT_IMAGES}</script></head><body>{''.join(sections)}</body></html>\n")
    return atomic_write_text(out / "report.html", page)
