"""`vinetrain control-eval`: the paper's Table II on a site folder (images/, depth/, manifest.csv).

The manifest (as `vinetrain synth` writes it, or a user's of the same layout) gives each frame's camera
orientation (centre, left, right) and its index in the drive; the controller runs over each orientation's
sequence in that order, from rest. Per class: mean and std of the abscissa of the chosen corridor and of v_x and
w_z, and the fault rate. v_x and w_z are the control law's raw outputs, before the EMA: the EMA starts from rest
and smooths over about 1 / alpha = 10 frames, so on short drives its ramp-up would dominate the means. Without
a model (`model=None`, the CLI's `--oracle`) the site's true masks (masks/) stand for the network: the controller's
own Table II. Depth frames pair with the images by name and a site without depth/ is warned of, as in `control`
(`vinetrain.control.run.inputs`).

JSON: {"settings": {the controller's settings and the threshold used; `--config` takes the file back},
"centre" | "left" | "right": {abscissa_mean, abscissa_std, v_x_mean, v_x_std, w_z_mean, w_z_std, fault_rate,
frames, mask_width (the abscissae are pixels of a mask this wide; the markdown scales them to 224)}}.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vinetrain.control.run.inputs import paired_depth, read_single_channel_mask, warn_no_depth
from vinetrain.control.run.pipeline import FramePipeline
from vinetrain.control.settings import SPCSettings
from vinetrain.control.spc import Command
from vinetrain.core import paper
from vinetrain.core.errors import VinetrainError
from vinetrain.core.io import atomic_write_text, check_outputs, read_depth, read_rgb, write_csv, write_json
from vinetrain.core.progress import track
from vinetrain.core.run import RunOptions
from vinetrain.core.site import Site
from vinetrain.frames.bags import extracted, is_bag
from vinetrain.runtime.predictor import ModelSpec, Predictor, load_model


def _orientation_from_name(site: Site, bag: Path) -> None:
    """A bag holds one drive; its camera orientation comes from its name (e.g. row3_left.bag), as Table II needs."""
    found = [name for name in paper.ORIENTATIONS if name in bag.stem.lower()]
    if len(found) != 1:
        raise VinetrainError(f"{bag}: control-eval needs each frame's camera orientation; name the bag after it "
                             f"(containing one of {', '.join(paper.ORIENTATIONS)}), or extract it with "
                             "`vinetrain extract-frames` and fill the manifest's orientation column")
    rows = site.rows()
    write_csv(site.manifest, [{**row, "orientation": found[0]} for row in rows], list(rows[0]))


def _stats(values: list[float]) -> tuple[float | None, float | None]:
    if not values:
        return None, None
    return float(np.mean(values)), float(np.std(values))


def control_eval(model: str | Path | None, data: str | Path, json_path: str | Path | None = None,
                 settings: SPCSettings | None = None, run: RunOptions | None = None, *,
                 markdown_path: str | Path | None = None) -> dict[str, dict]:
    """Table II of `model` (None: the site's true masks) on the site folder or bag `data`, one entry per
    orientation; written to `json_path` (with the settings used, under `settings`) and `markdown_path` when given."""
    settings, run = settings or SPCSettings(), run or RunOptions()
    if model is None and is_bag(data):
        raise VinetrainError(f"{data}: a bag has no true masks; give --model")
    check_outputs({"--json": json_path, "--markdown": markdown_path}, [data, model], run.overwrite)
    if is_bag(data):
        predictor = _predictor(model, run.device, settings)
        with extracted(data) as site:
            _orientation_from_name(site, Path(data))
            results, threshold = _table2(site, site.drives(), predictor, settings)
    else:
        site = Site(Path(data))
        groups = site.drives()  # the site's errors before the model is loaded
        results, threshold = _table2(site, groups, _predictor(model, run.device, settings), settings)
    if json_path is not None:
        write_json(json_path, {"settings": settings.record(threshold), **results})
    if markdown_path is not None:
        atomic_write_text(markdown_path, markdown(results))
    return results


def _predictor(model: str | Path | None, device: str, settings: SPCSettings) -> Predictor | None:
    return None if model is None else load_model(ModelSpec(Path(model), device, settings.runtime, settings.threads))


def _table2(site: Site, groups: dict[str, list[dict[str, str]]], predictor: Predictor | None,
            settings: SPCSettings) -> tuple[dict[str, dict], float | None]:
    """The results per orientation and the threshold the masks were cut at (None: true masks)."""
    if predictor is None and not site.masks.is_dir():
        raise VinetrainError(f"{site.root}: no masks/ folder, so no true masks to run the controller on; give --model")
    if not site.has_depth():
        warn_no_depth(f"{site.root}: no depth/ folder")
    results = {}
    for orientation, rows in groups.items():
        images = [site.images / row["file"] for row in rows]
        depths = paired_depth(images, site.depth, "depth/") if site.has_depth() else [None] * len(images)
        pipeline = FramePipeline(predictor, settings.spc(), on_fault="hold", threshold=settings.threshold)
        abscissa: list[float] = []
        v_x: list[float] = []
        w_z: list[float] = []
        faults = 0
        for image, depth_file in track(list(zip(images, depths, strict=True)), f"control-eval {orientation}",
                                       total=len(rows)):
            command = _step(pipeline, site, image, read_depth(depth_file) if depth_file is not None else None)
            if command.fault:
                faults += 1
                continue
            a, v, w = command.abscissa, command.v_x_raw, command.w_z_raw
            assert a is not None and v is not None and w is not None  # a frame without a fault has all three
            abscissa.append(a)
            v_x.append(v)
            w_z.append(w)
        (a_mean, a_std), (v_mean, v_std), (w_mean, w_std) = _stats(abscissa), _stats(v_x), _stats(w_z)
        results[orientation] = {"abscissa_mean": a_mean, "abscissa_std": a_std, "v_x_mean": v_mean, "v_x_std": v_std,
                                "w_z_mean": w_mean, "w_z_std": w_std, "fault_rate": faults / len(rows),
                                "frames": len(rows), "mask_width": pipeline.mask_size[1]}
    return results, FramePipeline(predictor, threshold=settings.threshold).threshold


def _step(pipeline: FramePipeline, site: Site, image: Path, depth: np.ndarray | None) -> Command:
    """One frame through the network, or (no network) its true mask, checked against its depth's size."""
    if pipeline.predictor is not None:
        return pipeline.step(read_rgb(image), depth)[0]
    mask = read_single_channel_mask(site.masks / f"{image.stem}.png")
    if depth is not None and depth.shape != mask.shape:
        raise VinetrainError(f"{image.stem}: its mask is {mask.shape[1]}x{mask.shape[0]} but its depth "
                             f"{depth.shape[1]}x{depth.shape[0]}: the depth must be aligned to the frame")
    return pipeline.step_mask(mask, depth)[0]


def markdown(results: dict[str, dict]) -> str:
    """Ours beside the paper's Table II (mean / std; FR in percent), from `control_eval`'s results or its JSON
    (whose `settings` are not a row). Abscissae are pixels of the mask the controller saw; a network of another
    width than the paper's 224 gets its abscissae scaled to 224 beside them, so the columns compare."""
    lines = ["| Class | | abscissa (of 224 px) | v_x [m/s] | w_z [rad/s] | FR [%] | frames |",
             "|---|---|---|---|---|---|---|"]

    def pair(mean: float | None, std: float | None, digits: int) -> str:
        return "n/a" if mean is None else f"{mean:.{digits}f} / {std:.{digits}f}"

    def abscissa(row: dict) -> str:
        width = row.get("mask_width", paper.INPUT_SIZE)
        own = pair(row["abscissa_mean"], row["abscissa_std"], 2)
        if width == paper.INPUT_SIZE or row["abscissa_mean"] is None:
            return own
        scale = paper.INPUT_SIZE / width
        return f"{pair(row['abscissa_mean'] * scale, row['abscissa_std'] * scale, 2)} ({own} of {width} px)"

    for name, row in results.items():
        if name == "settings":
            continue
        lines.append(f"| {name} | vinetrain | {abscissa(row)} | "
                     f"{pair(row['v_x_mean'], row['v_x_std'], 4)} | {pair(row['w_z_mean'], row['w_z_std'], 4)} | "
                     f"{100 * row['fault_rate']:.2f} | {row['frames']} |")
        ref = paper.TABLE2[name]
        lines.append(f"| {name} | paper | {pair(*ref['abscissa'], 2)} | {pair(*ref['v_x'], 4)} | "
                     f"{pair(*ref['w_z'], 4)} | {ref['fault_rate']:.2f} | |")
    return "\n".join(lines) + "\n"
