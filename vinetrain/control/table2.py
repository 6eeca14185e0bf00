"""`vinetrain control-eval`: the paper's Table II on a site folder (images/, depth/, manifest.csv).

The manifest (as `vinetrain synth` writes it, or a user's of the same layout) gives each frame's camera
orientation (centre, left, right) and its index in the drive; the controller runs over each orientation's
sequence in that order, from rest. Per class: mean and std of the abscissa of the chosen corridor and of v_x and
w_z, and the fault rate. v_x and w_z are the control law's raw outputs, before the EMA: the EMA starts from rest
and smooths over about 1 / alpha = 10 frames, so on short drives its ramp-up would dominate the means.

JSON: {"centre" | "left" | "right": {abscissa_mean, abscissa_std, v_x_mean, v_x_std, w_z_mean, w_z_std,
fault_rate, frames}}.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vinetrain.control.pipeline import FramePipeline
from vinetrain.control.spc import SPCConfig
from vinetrain.core import paper
from vinetrain.core.errors import VinetrainError
from vinetrain.core.io import read_depth, read_rgb, refuse_overlap, write_csv, write_json
from vinetrain.core.progress import track
from vinetrain.core.site import Site
from vinetrain.frames.bags import extracted, is_bag
from vinetrain.runtime.predictor import load_model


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


def control_eval(model: str | Path, data: str | Path, json_path: str | Path | None = None,
                 config: SPCConfig = SPCConfig(), device: str = "auto") -> dict[str, dict]:
    """Table II of `model` on the site folder `data`; written to `json_path` when given."""
    if is_bag(data):
        with extracted(data) as site:
            _orientation_from_name(site, Path(data))
            return control_eval(model, site.root, json_path, config, device)
    site = Site(Path(data))
    if json_path is not None:
        refuse_overlap(json_path, [site.root, model], replaces_out=False)
    groups = site.drives()
    predictor = load_model(model, device)
    has_depth = site.has_depth()
    results = {}
    for orientation, rows in groups.items():
        pipeline = FramePipeline(predictor, config, on_fault="hold")
        abscissa, v_x, w_z, faults = [], [], [], 0
        for row in track(rows, f"control-eval {orientation}", total=len(rows)):
            rgb = read_rgb(site.images / row["file"])
            depth = read_depth(site.depth_for(row["file"])) if has_depth else None
            command, _ = pipeline.step(rgb, depth)
            if command.fault:
                faults += 1
                continue
            abscissa.append(command.abscissa)
            v_x.append(command.v_x_raw)
            w_z.append(command.w_z_raw)
        (a_mean, a_std), (v_mean, v_std), (w_mean, w_std) = _stats(abscissa), _stats(v_x), _stats(w_z)
        results[orientation] = {"abscissa_mean": a_mean, "abscissa_std": a_std, "v_x_mean": v_mean, "v_x_std": v_std,
                                "w_z_mean": w_mean, "w_z_std": w_std, "fault_rate": faults / len(rows),
                                "frames": len(rows)}
    if json_path is not None:
        write_json(json_path, results)
    return results


def markdown(results: dict[str, dict]) -> str:
    """Ours beside the paper's Table II (mean / std; FR in percent)."""
    lines = ["| Class | | abscissa | v_x [m/s] | w_z [rad/s] | FR [%] | frames |", "|---|---|---|---|---|---|---|"]

    def pair(mean: float | None, std: float | None, digits: int) -> str:
        return "n/a" if mean is None else f"{mean:.{digits}f} / {std:.{digits}f}"

    for name, row in results.items():
        lines.append(f"| {name} | vinetrain | {pair(row['abscissa_mean'], row['abscissa_std'], 2)} | "
                     f"{pair(row['v_x_mean'], row['v_x_std'], 4)} | {pair(row['w_z_mean'], row['w_z_std'], 4)} | "
                     f"{100 * row['fault_rate']:.2f} | {row['frames']} |")
        ref = paper.TABLE2[name]
        lines.append(f"| {name} | paper | {pair(*ref['abscissa'], 2)} | {pair(*ref['v_x'], 4)} | "
                     f"{pair(*ref['w_z'], 4)} | {ref['fault_rate']:.2f} | |")
    return "\n".join(lines) + "\n"
