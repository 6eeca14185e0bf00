"""Write docs/synth_samples.png (RGB, depth, true mask and rough VIA polygons of the synthetic sites),
docs/field_samples.png (the same drives at the `clean` and `field` realism levels side by side) and
docs/layout_samples.png (the vsp, pergola and orchard layouts, straight and curved, at both levels).

python scripts/contact_sheet.py [--out docs/synth_samples.png] [--field-out docs/field_samples.png]
                                [--layout-out docs/layout_samples.png] [--sheets synth,field,layouts]
                                [--sites grugliasco,baone] [--seed 0]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import cv2
import numpy as np

from vinetrain.core.io import read_depth, read_json, read_mask, read_rgb, write_rgb
from vinetrain.synth import SynthConfig, synth
from vinetrain.world.overhead import LAYOUTS

TILE = (320, 240)
# (site, orientation) rows of the field sheet: the presets, an overcast random site, one with puddles, low sun.
FIELD_ROWS = (("grugliasco", "centre"), ("baone", "left"), ("site0", "right"), ("site3", "centre"),
              ("site2", "left"))
LAYOUT_SITE = "grugliasco"
CURVE_RADIUS_M = 30.0


def label(tile: np.ndarray, text: str) -> np.ndarray:
    tile = tile.copy()
    cv2.putText(tile, text, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(tile, text, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
    return tile


def depth_tile(depth: np.ndarray) -> np.ndarray:
    scaled = (np.clip(depth / 10.0, 0, 1) * 255).astype(np.uint8)
    colour = cv2.cvtColor(cv2.applyColorMap(scaled, cv2.COLORMAP_TURBO), cv2.COLOR_BGR2RGB)
    colour[depth == 0] = 0
    return colour


def mask_tile(mask: np.ndarray) -> np.ndarray:
    return np.repeat(mask[..., None] * 255, 3, 2).astype(np.uint8)


def frame_tiles(root: Path, site: str, name: str, title: str) -> list[np.ndarray]:
    return [
        label(read_rgb(root / site / "images" / f"{name}.jpg"), title),
        label(depth_tile(read_depth(root / site / "depth" / f"{name}.png")), "depth 0-10 m"),
        label(mask_tile(read_mask(root / site / "masks" / f"{name}.png")), "true canopy mask"),
    ]


def polygon_tile(root: Path, site: str, name: str) -> np.ndarray:
    """The frame with its rough VIA polygons drawn over it."""
    via = read_json(root / site / "via.json")["_via_img_metadata"]
    regions = next(entry["regions"] for entry in via.values() if entry["filename"] == f"{name}.jpg")
    overlay = read_rgb(root / site / "images" / f"{name}.jpg")
    for region in regions:
        shape = region["shape_attributes"]
        points = np.stack([shape["all_points_x"], shape["all_points_y"]], 1).astype(np.int32)
        cv2.polylines(overlay, [points.reshape(-1, 1, 2)], True, (255, 230, 0), 2, cv2.LINE_AA)
    return label(overlay, "rough VIA polygons")


def synth_sheet(tmp: Path, sites: list[str], seed: int) -> np.ndarray:
    root = synth(tmp / "s", SynthConfig(sites=sites, frames=2, seed=seed, width=TILE[0], height=TILE[1]))
    rows = []
    for site in sites:
        for orientation in ("centre", "left", "right"):
            name = f"{site}_{orientation}_0001"
            tiles = frame_tiles(root, site, name, f"{site} / {orientation}")
            rows.append(np.concatenate([*tiles, polygon_tile(root, site, name)], axis=1))
    return np.concatenate(rows, axis=0)


def layout_sheet(tmp: Path, seed: int) -> np.ndarray:
    """One row per layout and row shape: the field-level frame, then the clean one with its depth, true mask and
    rough polygons."""
    rows = []
    name = f"{LAYOUT_SITE}_centre_0001"
    for layout in LAYOUTS:
        for radius in (None, CURVE_RADIUS_M):
            shape = "straight" if radius is None else f"curved r = {radius:g} m"
            roots = {realism: synth(tmp / f"{layout}-{radius}-{realism}",
                                    SynthConfig(sites=[LAYOUT_SITE], frames=2, seed=seed, width=TILE[0],
                                                height=TILE[1], curve_radius=radius, realism=realism,
                                                layout=layout))
                     for realism in ("clean", "field")}
            field_rgb = label(read_rgb(roots["field"] / LAYOUT_SITE / "images" / f"{name}.jpg"),
                              f"field: {layout}, {shape}")
            tiles = frame_tiles(roots["clean"], LAYOUT_SITE, name, f"clean: {layout}, {shape}")
            rows.append(np.concatenate([field_rgb, *tiles, polygon_tile(roots["clean"], LAYOUT_SITE, name)], axis=1))
    return np.concatenate(rows, axis=0)


def field_sheet(tmp: Path, seed: int) -> np.ndarray:
    sites = list(dict.fromkeys(site for site, _ in FIELD_ROWS))
    roots = {
        realism: synth(tmp / realism, SynthConfig(sites=sites, frames=2, seed=seed, width=TILE[0], height=TILE[1],
                                                  realism=realism))
        for realism in ("clean", "field")
    }
    rows = []
    for site, orientation in FIELD_ROWS:
        name = f"{site}_{orientation}_0001"
        tiles = [tile for realism, root in roots.items()
                 for tile in frame_tiles(root, site, name, f"{realism}: {site} / {orientation}")]
        rows.append(np.concatenate(tiles, axis=1))
    return np.concatenate(rows, axis=0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("docs/synth_samples.png"))
    parser.add_argument("--field-out", type=Path, default=Path("docs/field_samples.png"))
    parser.add_argument("--layout-out", type=Path, default=Path("docs/layout_samples.png"))
    parser.add_argument("--sheets", default="synth,field,layouts", help="Which sheets to write.")
    parser.add_argument("--sites", default="grugliasco,baone")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    sheets = {
        "synth": (args.out, lambda tmp: synth_sheet(tmp, args.sites.split(","), args.seed)),
        "field": (args.field_out, lambda tmp: field_sheet(tmp, args.seed)),
        "layouts": (args.layout_out, lambda tmp: layout_sheet(tmp, args.seed)),
    }
    for key in args.sheets.split(","):
        out, make = sheets[key]
        with tempfile.TemporaryDirectory() as tmp:
            write_rgb(out, make(Path(tmp)))
        print(f"wrote {out}")


if __name__ == "__main__":
    main()
