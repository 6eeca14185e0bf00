"""`vinetrain pre-annotate`: a trained model draws the first canopy polygons, for an annotator to correct in VIA.

    canopy   = the model's probabilities resized (bilinear) to the image's size, above its threshold
    cleaned  = canopy without blobs of fewer than `min_area` pixels, its holes of fewer than `min_area` filled
    polygons = outlines of the cleaned canopy (cv2.findContours), simplified (cv2.approxPolyDP, `tolerance` px)
    OUT      = a VIA 2 project: per frame one polygon region per blob, region attributes type=vine, source=model
               (or, with `--format`, COCO JSON, CVAT for images 1.1 XML or Label Studio tasks: annotations.write)

Holes. VIA polygons have none, so each hole is joined to its blob's outline by a cut: the polygon runs along the
outline to the vertex nearest the hole, once round the hole the other way, and back along the same cut. The
cut's two edges cancel, so the polygon fills the blob less its holes under the non-zero winding rule (which VIA's
canvas and vinetrain.annotations.raster use), and `annotate-refine` reads the canopy back as drawn. In VIA the
cut shows as a line from the outline to the hole; the hole's vertices are dragged like any other. A hole drawn
as a region of its own could not work: annotate-refine rasterises the union of the regions. Canopy inside a
hole is a blob of its own.

Selection (`select` N). The frames, in name order, are split into N runs of (nearly) equal length, and from each the
one the model is least sure about is taken: the highest mean binary entropy of its probabilities, after a
piecewise-linear map that puts the model's threshold at 1/2, where it decides (an exported model may decide at 0.9),
over the pixels not left out (`ignore`: a watermark's doubt would otherwise pick its frame). One per run spreads the
frames over the drive: the N least sure frames overall are often neighbours that show the same stretch of row and
teach the model little more than one of them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from vinetrain.annotations.annotate import MODEL_SOURCE
from vinetrain.annotations.write import AnnotatedImage, coco_json, cvat_xml, labelstudio_tasks, via2_project
from vinetrain.control.run.inputs import listed
from vinetrain.core.config import at_least, setting
from vinetrain.core.errors import VinetrainError
from vinetrain.core.io import atomic_write_text, check_outputs, read_mask, read_rgb, require_suffix, write_json
from vinetrain.core.progress import track
from vinetrain.core.run import RunOptions
from vinetrain.runtime.postprocess import full_size_mask
from vinetrain.runtime.predictor import Predictor, load_model
from vinetrain.runtime.preprocess import to_network_input

SOURCE = MODEL_SOURCE  # region attribute `source` of every polygon drawn here (kept as drawn by annotate-refine)
OUTPUT_FORMATS = {"via": ".json", "coco": ".json", "cvat": ".xml", "labelstudio": ".json"}  # --format: suffix


@dataclass(frozen=True)
class PreannotateSettings:
    # Defaults measured on the demo's network and its test site (docs/data.md, "Pre-annotation").
    tolerance: float = setting(2.0, "Most a polygon may stray from the model's canopy outline, in image pixels "
                               "(cv2.approxPolyDP): larger gives fewer points.")
    min_area: int = setting(64, "Canopy blobs, and holes in the canopy, of fewer pixels than this are dropped "
                            "(holes filled).")
    select: int | None = setting(None, "Pre-annotate only this many frames, those the model is least sure about, "
                                 "one from each of as many equal runs of the name-ordered frames (unset: every "
                                 "frame).")

    def __post_init__(self) -> None:
        source = "pre-annotation settings"
        at_least(source, "tolerance", self.tolerance, 0)
        at_least(source, "min_area", self.min_area, 0)
        if self.select is not None:
            at_least(source, "select", self.select, 1)


def probabilities(predictor: Predictor, rgb: np.ndarray) -> np.ndarray:
    """The model's canopy probabilities at its input size: float32 H x W."""
    height, width = predictor.input_size
    return np.asarray(predictor.predict(to_network_input(rgb, (height, width))))[0, 0]


def canopy_mask(predictor: Predictor, rgb: np.ndarray) -> np.ndarray:
    """The model's canopy at the image's size: bool H x W. The probabilities are resized, not the thresholded mask,
    so that outlines come out smooth instead of in steps of the upscaling factor."""
    return full_size_mask(probabilities(predictor, rgb), rgb.shape[:2], predictor.threshold)


def uncertainty(probs: np.ndarray, threshold: float, ignore: np.ndarray | None = None) -> float:
    """Mean binary entropy (bits, 0 = sure, 1 = undecided) of the probabilities, mapped so the threshold is 1/2,
    over the pixels not in `ignore` (bool, the probabilities' size; all of them left out: 0)."""
    p = np.asarray(probs, dtype=np.float64)
    if ignore is not None:
        p = p[~ignore]
        if p.size == 0:
            return 0.0
    q = np.where(p < threshold, p / (2 * threshold), 0.5 + (p - threshold) / (2 * (1 - threshold)))
    q = np.clip(q, 1e-12, 1 - 1e-12)  # 0 log 0 = 0
    return float(np.mean(-(q * np.log2(q) + (1 - q) * np.log2(1 - q))))


def ignored_at(ignore: Path | None, frame: Path, size: tuple[int, int]) -> np.ndarray | None:
    """The pixels of `frame` to leave out, from IGNORE/<frame stem>.png when there is one, at `size` (height,
    width): a pixel is left out when any of the area it covers is."""
    path = ignore / f"{frame.stem}.png" if ignore is not None else None
    if path is None or not path.is_file():
        return None
    mask = read_mask(path)
    return cv2.resize(mask.astype(np.float32), size[::-1], interpolation=cv2.INTER_AREA) > 0


def select_frames(scores: Sequence[float], count: int) -> list[int]:
    """Indices of `count` frames: the highest score (the first on ties) of each of `count` equal runs."""
    if not 1 <= count <= len(scores):
        raise VinetrainError(f"--select {count}: choose between 1 and the {len(scores)} frames")
    values = np.asarray(scores, dtype=np.float64)
    return [int(run[np.argmax(values[run])]) for run in np.array_split(np.arange(len(values)), count)]


def clean(mask: np.ndarray, min_area: int) -> np.ndarray:
    """`mask` without blobs (8-connected) of fewer than `min_area` pixels, its holes (4-connected background not
    touching the border) of fewer than `min_area` filled: the connectivities findContours traces them with."""
    mask = mask.astype(bool)
    _, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    small = np.flatnonzero(stats[:, cv2.CC_STAT_AREA] < min_area)
    kept = mask & ~np.isin(labels, small[small > 0])  # label 0: the zero pixels, not a component
    _, labels, stats, _ = cv2.connectedComponentsWithStats((~kept).astype(np.uint8), connectivity=4)
    height, width = mask.shape
    left, top = stats[:, cv2.CC_STAT_LEFT], stats[:, cv2.CC_STAT_TOP]
    inside = (left > 0) & (top > 0) & (left + stats[:, cv2.CC_STAT_WIDTH] < width) & \
        (top + stats[:, cv2.CC_STAT_HEIGHT] < height)
    holes = np.flatnonzero(inside & (stats[:, cv2.CC_STAT_AREA] < min_area))
    return kept | np.isin(labels, holes[holes > 0])


def canopy_polygons(mask: np.ndarray, tolerance: float = 2.0, min_area: int = 64) -> list[np.ndarray]:
    """VIA polygons (each (N, 2) x, y in pixels) whose union, by the non-zero rule, is the cleaned `mask`: one per
    blob, its holes joined to it by cuts (see the module's docstring).

    findContours traces the centres of the boundary pixels, half a pixel inside the canopy's edge, which would
    lose a row and a column of every blob when read back. The mask is traced at twice its size instead, whose
    boundary centres lie a quarter pixel inside the edge, and rounding puts them on it: whole-pixel coordinates,
    as VIA stores them.
    """
    doubled = clean(mask, min_area).astype(np.uint8).repeat(2, axis=0).repeat(2, axis=1)
    contours, hierarchy = cv2.findContours(doubled, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_SIMPLE)
    if not contours:
        return []
    rings = [_simplify(contour, tolerance) for contour in contours]
    polygons = []
    for index, (_, _, child, parent) in enumerate(hierarchy[0]):
        ring = rings[index]
        if parent != -1 or ring is None:
            continue
        holes = []
        while child != -1:  # RETR_CCOMP: an outline's children are its holes, linked by `next`
            if rings[child] is not None:
                holes.append(_oriented(rings[child], clockwise=True))
            child = hierarchy[0][child][0]
        polygons.append(_bridge(_oriented(ring, clockwise=False), holes))
    return polygons


def _simplify(contour: np.ndarray, tolerance: float) -> np.ndarray | None:
    """The contour simplified, in image coordinates (the doubled mask's pixel centres halved, rounded onto pixel
    edges); None below 3 points."""
    points = cv2.approxPolyDP(contour, 2 * tolerance, closed=True).reshape(-1, 2)
    return np.rint((points + 0.5) / 2) if len(points) >= 3 else None


def _oriented(ring: np.ndarray, clockwise: bool) -> np.ndarray:
    # Shoelace sign; in image coordinates (y down) a positive area runs clockwise on screen.
    x, y = ring[:, 0], ring[:, 1]
    area = np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y)
    return ring if (area > 0) == clockwise else ring[::-1]


def _bridge(outline: np.ndarray, holes: Sequence[np.ndarray]) -> np.ndarray:
    """One ring: `outline`, entering each hole (oriented against it) from the outline vertex nearest to it and
    going back along the same cut."""
    attached: dict[int, list[np.ndarray]] = {}
    for hole in holes:
        distances = ((outline[:, None, :] - hole[None, :, :]) ** 2).sum(axis=2)
        vertex, entry = np.unravel_index(np.argmin(distances), distances.shape)
        attached.setdefault(int(vertex), []).append(np.roll(hole, -int(entry), axis=0))
    parts = []
    for index, point in enumerate(outline):
        parts.append(point[None])
        for hole in attached.get(index, []):
            parts += [hole, hole[:1], point[None]]
    return np.concatenate(parts)


def model_drawn(project: dict) -> dict:
    """The VIA 2 project with region attribute `source` = model on every region, declared as a dropdown so that
    the annotator can set it to `person` on the regions they redraw."""
    for entry in project["_via_img_metadata"].values():
        for region in entry["regions"]:
            region["region_attributes"]["source"] = SOURCE
    project["_via_attributes"]["region"]["source"] = {
        "type": "dropdown",
        "description": "who drew the region",
        "options": {SOURCE: "vinetrain pre-annotate", "person": "drawn or corrected by hand"},
        "default_options": {"person": True},
    }
    return project


def preannotate(model: str | Path, images: str | Path, out: str | Path,
                settings: PreannotateSettings = PreannotateSettings(), run: RunOptions | None = None, *,
                ignore: str | Path | None = None, label_format: str = "via") -> list[AnnotatedImage]:
    """Write the VIA 2 project `out` with the model's canopy polygons on every frame of `images`, or on the
    `settings.select` frames chosen as the module's docstring says, leaving out of the choice the pixels marked
    in the folder `ignore` (a site's ignore/: IGNORE/<frame stem>.png, for the frames that need one); returns the
    frames written, in name order."""
    run = run or RunOptions()
    images, out = Path(images), Path(out)
    ignore = Path(ignore) if ignore is not None else None
    if ignore is not None and not ignore.is_dir():
        raise VinetrainError(f"--ignore {ignore}: folder not found")
    files = listed(images, "--images", "images")
    if settings.select is not None and settings.select > len(files):
        raise VinetrainError(f"--select {settings.select}: {images} has only {len(files)} image(s)")
    if label_format not in OUTPUT_FORMATS:
        raise VinetrainError(f"--format {label_format!r}: choose one of {', '.join(OUTPUT_FORMATS)}")
    require_suffix("--out", out, OUTPUT_FORMATS[label_format])
    check_outputs({"--out": out}, [images, model, ignore], run.overwrite)
    predictor = load_model(model, run.device)
    if not 0 < predictor.threshold < 1:
        raise VinetrainError(f"{model}: threshold {predictor.threshold} is not between 0 and 1; not a model "
                             "of probabilities")
    chosen = files
    if settings.select is not None:
        scores = [uncertainty(probabilities(predictor, read_rgb(path)), predictor.threshold,
                              ignored_at(ignore, path, predictor.input_size))
                  for path in track(files, "ranking frames", total=len(files))]
        chosen = [files[index] for index in select_frames(scores, settings.select)]
    annotated = []
    for path in track(chosen, "drawing polygons", total=len(chosen)):
        rgb = read_rgb(path)
        polygons = canopy_polygons(canopy_mask(predictor, rgb), settings.tolerance, settings.min_area)
        annotated.append(AnnotatedImage(path.name, path.stat().st_size, polygons, width=rgb.shape[1],
                                        height=rgb.shape[0]))
    if label_format == "via":
        write_json(out, model_drawn(via2_project(annotated, project_name=f"vinetrain pre-annotate {images.name}")))
    elif label_format == "coco":
        write_json(out, coco_json(annotated, SOURCE))
    elif label_format == "cvat":
        atomic_write_text(out, cvat_xml(annotated, SOURCE))
    else:
        write_json(out, labelstudio_tasks(annotated, f"vinetrain pre-annotate {Path(model).name}"))
    return annotated
