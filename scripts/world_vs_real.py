"""How the synthetic world's frames compare with real in-row frames: where the canopy is and how much of it.

    python scripts/world_vs_real.py [--real ../shared/real-frames] [--sites 24] [--out docs]

Renders --sites random sites of each realism level (clean, field, photo; vsp rows, 2 frames per camera
orientation, 320x240) and, for every frame, real or rendered, measures from its canopy mask: the canopy's share of
the pixels, the canopy band's vertical position (the 10th, 50th and 90th percentiles of the canopy pixels'
rows, as shares of the image height from the top), and how bright the canopy is against the ground below it
(mean CIE L* of the canopy minus that of the pixels under the band's lowest 2%: a world whose canopy is always
darker than its ground teaches a network that darkness is canopy). Writes OUT/world_vs_real.json,
OUT/world_vs_real.png (the distributions), OUT/photo_samples.jpg (photo frames of 8 sites beside their true
masks) and prints the table of docs/real_rows.md. The real folder holds images/ and masks/ (any size).
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import cv2
import numpy as np

from vinetrain.core.figures import pyplot, write_figure
from vinetrain.core.io import read_mask, read_rgb, write_json, write_rgb
from vinetrain.synth import SynthConfig, synth

LEVELS = ("clean", "field", "photo")
STATS = ("canopy share", "band top (10%)", "band middle (50%)", "band bottom (90%)", "canopy - ground L*")


def frame_stats(rgb: np.ndarray, mask: np.ndarray) -> list[float]:
    rows = np.nonzero(mask)[0]
    if len(rows) == 0:
        return [0.0, *[float("nan")] * (len(STATS) - 1)]
    lightness = cv2.cvtColor(rgb, cv2.COLOR_RGB2LAB)[..., 0].astype(np.float64) * (100 / 255)
    below = (np.arange(mask.shape[0]) > np.percentile(rows, 98))[:, None] & ~mask
    contrast = lightness[mask].mean() - lightness[below].mean() if below.any() else float("nan")
    return [float(mask.mean()), *(float(np.percentile(rows, q)) / mask.shape[0] for q in (10, 50, 90)),
            float(contrast)]


def folder_stats(masks: list[Path]) -> np.ndarray:
    """Stats of each mask in a masks/ folder with its image in the images/ folder beside it (any extension)."""
    values = []
    for path in sorted(masks):
        image = next(path.parent.parent.joinpath("images").glob(f"{path.stem}.*"))
        values.append(frame_stats(read_rgb(image), read_mask(path)))
    return np.array(values)


def rendered(level: str, sites: int, root: Path) -> list[Path]:
    names = [f"stats-{index:02d}" for index in range(sites)]
    synth(root / level, SynthConfig(sites=names, frames=2, seed=7, width=320, height=240, realism=level))
    return sorted((root / level).glob("*/masks/*.png"))


def table(results: dict[str, np.ndarray]) -> str:
    lines = ["| frames | n | " + " | ".join(STATS) + " |", "|---|---|" + "---|" * len(STATS)]
    for name, values in results.items():
        digits = [2] * (len(STATS) - 1) + [0]
        cells = [f"{np.nanmean(values[:, i]):.{d}f} ({np.nanpercentile(values[:, i], 10):.{d}f} to "
                 f"{np.nanpercentile(values[:, i], 90):.{d}f})" for i, d in enumerate(digits)]
        lines.append(f"| {name} | {len(values)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot(results: dict[str, np.ndarray], path: Path) -> None:
    plt = pyplot()
    figure, axes = plt.subplots(1, 3, figsize=(14, 3.6))
    for name, values in results.items():
        real = name.startswith("real")
        style = {"color": "black", "linewidth": 2.5} if real else {"linewidth": 1.5}
        for axis, column, label, limits in (
                (axes[0], 0, "canopy share of the frame", (0, 1)),
                (axes[1], 2, "canopy band middle (share of height from the top)", (0, 1)),
                (axes[2], 4, "canopy L* minus the ground's below it", (-40, 40))):
            data = np.sort(values[:, column][np.isfinite(values[:, column])])
            axis.plot(data, np.linspace(0, 1, len(data)), label=f"{name} ({len(data)})", **style)
            axis.set_xlabel(label)
            axis.set_xlim(*limits)
    axes[0].set_ylabel("share of frames (cumulative)")
    axes[0].legend(fontsize=8)
    figure.suptitle("Synthetic worlds against real in-row frames")
    figure.tight_layout()
    write_figure(path, figure)


def samples(masks: list[Path], path: Path, count: int = 8) -> None:
    """The first centre frame of `count` sites, each beside its true mask, two to a row."""
    firsts = [m for m in masks if m.stem.endswith("_centre_0000")][:count]
    tiles = [np.hstack([read_rgb(m.parent.parent / "images" / f"{m.stem}.jpg"),
                        np.repeat(read_mask(m)[..., None], 3, 2).astype(np.uint8) * 255]) for m in firsts]
    write_rgb(path, np.vstack([np.hstack(tiles[i:i + 2]) for i in range(0, len(tiles) - 1, 2)]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--real", type=Path, default=Path(__file__).resolve().parents[1].parent / "shared" /
                        "real-frames")
    parser.add_argument("--sites", type=int, default=24)
    parser.add_argument("--out", type=Path, default=Path("docs"))
    args = parser.parse_args()
    results = {f"real ({args.real.name})": folder_stats(list((args.real / "masks").glob("*.png")))}
    with tempfile.TemporaryDirectory(prefix="vinetrain-stats-") as folder:
        for level in LEVELS:
            masks = rendered(level, args.sites, Path(folder))
            results[f"synthetic {level}"] = folder_stats(masks)
        samples(masks, args.out / "photo_samples.jpg")
    write_json(args.out / "world_vs_real.json", {name: values.tolist() for name, values in results.items()})
    plot(results, args.out / "world_vs_real.png")
    print(table(results))


if __name__ == "__main__":
    main()
