"""Vegetation index maps on the canopy the network segments (the paper's "Vegetation assessment").

    canopy = network output > threshold, at the network's input size, resized (nearest) to the image's size
    raw    = index_map(rgb, name)                       # per pixel, float64
    shown  = raw on canopy, clipped to its 2nd-98th percentile, min-max scaled to [0, 1]; the rest dimmed grey

Indices, on RGB in [0, 1] (0 where a denominator is 0):

    gr    (G - R) / (G + R)              normalised green-red difference (NGRDI)
    exg   (2G - R - B) / (R + G + B)     excess green on chromatic coordinates (as the mask refinement uses)
    vari  (G - R) / (G + R - B)          Visible Atmospherically Resistant Index: the authors' notebook index
    gli   (2G - R - B) / (2G + R + B)    Green Leaf Index

The authors' (G - R) / (G + R - B) is VARI, so it is `vari` (the default), and `gr` is the plain green-red ratio.
Per image, OUT/<stem>.png shows the image beside the map with a colour bar, and OUT/stats.csv holds the raw
(unscaled) index over the canopy pixels: its mean, std and 10th / 50th / 90th percentiles.
"""

from __future__ import annotations

from collections.abc import Callable, Collection
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, get_args

import cv2
import numpy as np

from vinetrain.annotations.refine import excess_green
from vinetrain.control.run.inputs import listed
from vinetrain.control.run.pipeline import resize_nearest
from vinetrain.core.config import check_choices, one_of, setting
from vinetrain.core.errors import VinetrainError
from vinetrain.core.io import check_outputs, read_rgb, staged_dir, write_csv, write_rgb
from vinetrain.core.progress import track
from vinetrain.core.run import RunOptions
from vinetrain.runtime.predictor import Predictor, load_model
from vinetrain.runtime.preprocess import to_network_input

STATS_COLUMNS = ("image", "canopy_share", "index", "mean", "std", "p10", "p50", "p90")
OUTLIER_PERCENTILES = (2.0, 98.0)  # the authors remove outliers before min-max scaling
# ColorBrewer's RdYlGn (11 classes), red (low) to green (high), the usual palette of vegetation maps; interpolated
# linearly between its colours, as matplotlib's "RdYlGn" is, so that the runtime install draws maps without it.
RDYLGN = ("a50026", "d73027", "f46d43", "fdae61", "fee08b", "ffffbf", "d9ef8b", "a6d96a", "66bd63", "1a9850",
          "006837")
_ANCHORS = np.array([[int(code[i:i + 2], 16) / 255.0 for i in (0, 2, 4)] for code in RDYLGN])
DIM = 0.35  # brightness of the grey background: dark enough that the coloured canopy stands out
# On [0, 1] values of 8-bit images the smallest non-zero denominator is 1/255; anything below this is the rounding
# of a sum that is 0 exactly (e.g. G + R - B of 0.2 + 0.3 - 0.5), which would otherwise give a value of ~1e16.
ZERO = 1e-9

Index = Literal["gr", "exg", "vari", "gli"]  # the one declaration of the choice
INDICES: tuple[Index, ...] = get_args(Index)
LABELS: dict[Index, str] = {
    "gr": "GR (G - R) / (G + R)",
    "exg": "ExG 2g - r - b",
    "vari": "VARI (G - R) / (G + R - B)",
    "gli": "GLI (2G - R - B) / (2G + R + B)",
}


@dataclass(frozen=True)
class VegindexSettings:
    index: Index = setting("vari", "gr: (G-R)/(G+R); exg: 2g-r-b on chromatic coordinates; vari: (G-R)/(G+R-B), "
                           "the authors' index; gli: (2G-R-B)/(2G+R+B).")

    def __post_init__(self) -> None:
        check_choices("vegindex", self)


def _ratio(numerator: np.ndarray, denominator: np.ndarray) -> np.ndarray:
    return np.divide(numerator, denominator, out=np.zeros_like(numerator), where=np.abs(denominator) > ZERO)


def _as_unit_rgb(rgb: np.ndarray) -> np.ndarray:
    """float64 RGB in [0, 1]: uint8 images are divided by 255, floats taken as they are."""
    array = np.asarray(rgb)
    if array.ndim < 1 or array.shape[-1] != 3:
        raise VinetrainError(f"expected RGB values (..., 3), got shape {array.shape}")
    return array.astype(np.float64) / 255.0 if array.dtype == np.uint8 else array.astype(np.float64)


_FORMULAS: dict[str, Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]] = {
    "gr": lambda r, g, b: _ratio(g - r, g + r),
    "vari": lambda r, g, b: _ratio(g - r, g + r - b),
    "gli": lambda r, g, b: _ratio(2 * g - r - b, 2 * g + r + b),
}


def index_map(rgb: np.ndarray, name: Index) -> np.ndarray:
    """Index `name` (gr, exg, vari, gli) per pixel of RGB values (..., 3), uint8 or float in [0, 1]: float64 (...)."""
    one_of("vegindex", "index", name, INDICES)
    unit = _as_unit_rgb(rgb)
    if name == "exg":
        return excess_green(unit)
    return _FORMULAS[name](unit[..., 0], unit[..., 1], unit[..., 2])


def canopy_mask(predictor: Predictor, rgb: np.ndarray) -> np.ndarray:
    """The network's thresholded output at its input size, resized (nearest) to the image: bool H x W."""
    size = tuple(predictor.input_size)
    probabilities = predictor.predict(to_network_input(rgb, size))  # type: ignore[arg-type]
    return resize_nearest(probabilities[0, 0] > predictor.threshold, rgb.shape[:2])


def outlier_range(values: np.ndarray) -> tuple[float, float]:
    """The 2nd and 98th percentile of `values` (the canopy pixels' index)."""
    low, high = np.percentile(values, OUTLIER_PERCENTILES)
    return float(low), float(high)


def scale_canopy(raw: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """The canopy's index clipped to its outlier range and min-max scaled to [0, 1]; NaN off the canopy.

    A canopy of one value throughout has no range to scale: it is shown at 0.5, the middle of the colour map.
    """
    scaled = np.full(raw.shape, np.nan)
    if not mask.any():
        return scaled
    low, high = outlier_range(raw[mask])
    clipped = np.clip(raw[mask], low, high)
    scaled[mask] = (clipped - low) / (high - low) if high > low else 0.5
    return scaled


def palette(values: np.ndarray) -> np.ndarray:
    """RGB in [0, 1] (shape values.shape + (3,)) of RdYlGn at `values` in [0, 1]."""
    stops = np.linspace(0.0, 1.0, len(_ANCHORS))
    return np.stack([np.interp(values, stops, _ANCHORS[:, channel]) for channel in range(3)], axis=-1)


def colour_map(rgb: np.ndarray, scaled: np.ndarray) -> np.ndarray:
    """RGB uint8: the colour map of `scaled` on the canopy (finite values), the image dimmed grey elsewhere."""
    unit = _as_unit_rgb(rgb)
    grey = DIM * (unit @ np.array([0.299, 0.587, 0.114]))  # ITU-R 601 luma
    shown = np.repeat(grey[..., None], 3, axis=-1)
    canopy = np.isfinite(scaled)
    shown[canopy] = palette(scaled[canopy])
    return np.clip(np.rint(shown * 255.0), 0, 255).astype(np.uint8)


def canopy_stats(image: str, raw: np.ndarray, mask: np.ndarray, name: Index) -> dict[str, object]:
    """One row of stats.csv: the raw index over the canopy pixels (None, an empty cell, without canopy)."""
    row: dict[str, object] = {"image": image, "canopy_share": round(float(mask.mean()), 6), "index": name}
    values = raw[mask]
    summary = dict.fromkeys(STATS_COLUMNS[3:])
    if values.size:
        p10, p50, p90 = np.percentile(values, (10, 50, 90))
        summary = {"mean": values.mean(), "std": values.std(), "p10": p10, "p50": p50, "p90": p90}
    return row | {key: None if value is None else round(float(value), 6) for key, value in summary.items()}


PANEL_HEIGHT = 360  # pixels of the image and its map in the figure: small frames are enlarged to it
TITLE_HEIGHT, BAR_WIDTH, LABELS_WIDTH = 30, 18, 86
WHITE, BLACK = (255, 255, 255), (0, 0, 0)


def render(path: Path, rgb: np.ndarray, raw: np.ndarray, mask: np.ndarray, name: Index) -> Path:
    """The image and its index map side by side under their titles, and a colour bar in raw index units over the
    outlier range (the map is linear in the clipped index, so the bar can give the raw values its colours stand
    for). Drawn with OpenCV, so that the runtime install writes it."""
    height, width = rgb.shape[:2]
    size = (max(1, round(width * PANEL_HEIGHT / height)), PANEL_HEIGHT)
    image = cv2.resize(np.ascontiguousarray(rgb), size, interpolation=cv2.INTER_AREA)
    shown = cv2.resize(colour_map(rgb, scale_canopy(raw, mask)), size, interpolation=cv2.INTER_NEAREST)
    low, high = outlier_range(raw[mask]) if mask.any() else (0.0, 1.0)
    bar = np.full((PANEL_HEIGHT, BAR_WIDTH + LABELS_WIDTH, 3), 255, np.uint8)
    ramp = np.linspace(1.0, 0.0, PANEL_HEIGHT)[:, None].repeat(BAR_WIDTH, axis=1)  # high at the top
    bar[:, :BAR_WIDTH] = np.rint(palette(ramp) * 255).astype(np.uint8)
    for share in (0.0, 0.25, 0.5, 0.75, 1.0):
        y = int(round((1.0 - share) * (PANEL_HEIGHT - 1)))
        cv2.line(bar, (BAR_WIDTH, y), (BAR_WIDTH + 4, y), BLACK, 1)
        label_y = min(max(y + 4, 10), PANEL_HEIGHT - 3)
        cv2.putText(bar, f"{low + share * (high - low):.3g}", (BAR_WIDTH + 7, label_y), cv2.FONT_HERSHEY_SIMPLEX,
                    0.4, BLACK, 1, cv2.LINE_AA)
    body = np.concatenate([image, np.full((PANEL_HEIGHT, 8, 3), 255, np.uint8), shown, bar], axis=1)
    title = np.full((TITLE_HEIGHT, body.shape[1], 3), 255, np.uint8)
    right = (f"{LABELS[name]} on canopy ({100 * mask.mean():.1f}% of pixels), clipped to "
             f"p{OUTLIER_PERCENTILES[0]:g}-p{OUTLIER_PERCENTILES[1]:g}") if mask.any() else "no canopy"
    for x, text in ((4, path.stem), (size[0] + 12, right)):
        cv2.putText(title, text, (x, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.45, BLACK, 1, cv2.LINE_AA)
    return write_rgb(path, np.concatenate([title, body], axis=0))


def _images(folder: Path) -> list[Path]:
    files = listed(folder, "--images", "images")
    stems: dict[str, Path] = {}
    for path in files:
        # OUT/<stem>.png: a.jpg and a.png would write the same file.
        if path.stem in stems:
            raise VinetrainError(f"{folder}: {stems[path.stem].name} and {path.name} would both be written to "
                                 f"{path.stem}.png; rename one")
        stems[path.stem] = path
    return files


def _refuse_colourless(path: Path, rgb: np.ndarray) -> None:
    # read_rgb gives a grayscale file three equal channels; on those every index here is 0 (G - R = 0, and so
    # 2G - R - B), a map that would look like a finding.
    if (rgb[..., 0] == rgb[..., 1]).all() and (rgb[..., 1] == rgb[..., 2]).all():
        raise VinetrainError(f"{path}: a colourless image (grayscale, or R = G = B in every pixel), on which every "
                             "RGB vegetation index is 0; give colour images")


def vegindex(model: str | Path, images: str | Path, out: str | Path, settings: VegindexSettings | None = None,
             run: RunOptions | None = None, *, only: Collection[str] | None = None) -> list[dict[str, object]]:
    """Write OUT/<stem>.png per image of `images` (or of those named in `only`) and OUT/stats.csv; returns the
    stats rows."""
    index, run = (settings or VegindexSettings()).index, run or RunOptions()
    images, out = Path(images), Path(out)
    files = _images(images)
    if only is not None:
        missing = set(only) - {path.name for path in files}
        if missing:
            raise VinetrainError(f"{images}: no image {', '.join(sorted(missing))}")
        files = [path for path in files if path.name in only]
    check_outputs({"--out": out}, [images, model], run.overwrite, folders=("--out",))
    predictor = load_model(model, run.device)
    rows = []
    with staged_dir(out, run.overwrite) as staging:
        for path in track(files, f"{index} maps", total=len(files)):
            rgb = read_rgb(path)
            _refuse_colourless(path, rgb)
            mask = canopy_mask(predictor, rgb)
            raw = index_map(rgb, index)
            render(staging / f"{path.stem}.png", rgb, raw, mask, index)
            rows.append(canopy_stats(path.name, raw, mask, index))
        write_csv(staging / "stats.csv", rows, STATS_COLUMNS)
    return rows
