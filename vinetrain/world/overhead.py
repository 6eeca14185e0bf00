"""Layouts whose canopy closes over the corridor: the pergola vineyard and the orchard, beside the vsp rows.

* `vsp` (vertical shoot positioning): today's rows, hedges of canopy between wires, open sky above the corridor.
* `pergola`: vines on trunks in rows under a horizontal trellis at about 2 m; their canopy spreads over it and
  covers the corridors. Along the rows, leaves hang from the trellis in a curtain; posts stand in the rows.
* `orchard`: pear- or apple-like trees 3-4.5 m tall in rows 3.5-5 m apart, their crowns meeting over the corridor.

The renderer's row layers (vertical walls on the row lines) still carry trunks, posts and the canopy along the
rows; what spans the corridors is an `Overhead`: the underside of the canopy, a surface whose height depends
only on where it is across the rows, lowest under a row (`low`, where leaves hang or crowns droop) and highest over
a midline (`high`). A pixel looking up finds it by marching along its ray: the first of MARCH_STEPS samples above
the surface brackets the crossing, which BISECTIONS halvings then pin down (the vault is gentle, so the first
bracket is the first crossing up to a sample's spacing). Holes in the canopy show the sky; the overhead hides the
rows behind it, and the rows in front of it hide it, by the same z-depth test as everything else.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Literal, get_args

import numpy as np

from vinetrain.core.config import one_of
from vinetrain.world import lighting
from vinetrain.world.appearance import Appearance
from vinetrain.world.field import MAX_HEIGHT_M
from vinetrain.world.geometry import Overhead, RowStyle
from vinetrain.world.noise import sample

Layout = Literal["vsp", "pergola", "orchard"]  # the one declaration of the choice
LAYOUTS: tuple[Layout, ...] = get_args(Layout)
# Room above the tallest canopy top for the field level's ragged outline and shoots: the candidate pixels of a
# row reach MAX_HEIGHT_M (field) or MAX_PLANT_HEIGHT (clean) plus the layout's height gain.
FIELD_MARGIN_M = 0.45
DEFAULT_ROWS = {"vsp": 12, "pergola": 10, "orchard": 8}  # fewer wide rows, so a 30 m curve still fits them
FAR_M = 80.0  # as the row layers: beyond, the overhead is below a pixel
MARCH_STEPS = 6
BISECTIONS = 5
UNDERSIDE_LIGHT = 0.35  # share of the sunlight that reaches the canopy's underside through the leaves


def check_layout(source: str, layout: str) -> None:
    one_of(source, "layout", layout, LAYOUTS)


def layout_geometry(layout: str, appearance: Appearance,
                    rng: np.random.Generator) -> tuple[Appearance, RowStyle, Overhead | None]:
    """The site's appearance with the layout's row geometry, what stands in its rows and its overhead canopy.

    `vsp` keeps the site as it is; the others draw their geometry from `rng`, a stream of their own, so that the
    site's colours and light stay the same in every layout."""
    check_layout("world", layout)
    if layout == "vsp":
        return appearance, RowStyle(), None

    def u(low: float, high: float) -> float:
        return float(rng.uniform(low, high))

    rows: dict[str, Any]  # the Appearance fields of the layout's rows
    if layout == "pergola":
        bottom, top = u(1.15, 1.4), u(1.95, 2.05)
        rows = dict(row_spacing=u(2.8, 3.4), plant_spacing=(1.0, 1.5), canopy_bottom=(bottom, bottom + 0.2),
                    canopy_top=(top, top + 0.05), canopy_thickness=(0.35, 0.6), canopy_density=(0.6, 0.8),
                    missing_plants=0.03)
        trellis = u(1.95, 2.05)
        style = RowStyle("pergola", trunk_half_width=0.045, pole_height=trellis + 0.05, wire_heights=(trellis,),
                         height_gain=top + 0.05 + FIELD_MARGIN_M - MAX_HEIGHT_M)
        over = Overhead(low=trellis - u(0.15, 0.25), high=trellis + 0.05, density=u(0.8, 0.9), texel=0.03)
    else:
        bottom, top = u(0.3, 0.5), u(3.0, 4.0)
        rows = dict(row_spacing=u(3.5, 5.0), plant_spacing=(1.3, 2.2), canopy_bottom=(bottom, bottom + 0.3),
                    canopy_top=(top, top + 0.5), canopy_thickness=(1.2, 1.8), canopy_density=(0.7, 0.85),
                    missing_plants=0.02)
        style = RowStyle("orchard", trunk_half_width=0.08, pole_height=0.0, wire_heights=(),
                         height_gain=top + 0.5 + FIELD_MARGIN_M - MAX_HEIGHT_M)
        meet = u(1.7, 2.0)
        over = Overhead(low=meet - u(0.3, 0.5), high=meet, density=u(0.7, 0.85), texel=0.025)
    return dataclasses.replace(appearance, **rows), style, over


def underside(layout, across: np.ndarray) -> np.ndarray:
    """Height of the overhead's underside: `low` on the row lines, `high` on the midlines, a parabola between
    (the canopy hangs lowest, with a crease, under each row; no sine: it is evaluated a dozen times a pixel)."""
    over = layout.overhead
    phase = (across - layout.row_offsets[0]) / layout.spacing  # integers on rows, half-integers on midlines
    off_row = np.abs(phase - np.rint(phase))  # 0 on a row line, 0.5 on a midline
    return over.low + (over.high - over.low) * 4.0 * off_row * (1.0 - off_row)


def paint(world, pose, directions: np.ndarray, n_u: np.ndarray, yc: np.ndarray, rgb: np.ndarray,
          z_depth: np.ndarray, mask: np.ndarray, fragile: np.ndarray | None) -> np.ndarray:
    """Put the overhead canopy into a level camera's flat (H*W) buffers where it is nearer than the rows (z-depth
    0: nothing there yet); returns the pixels it covers."""
    layout, over, cam_h = world.layout, world.layout.overhead, world.camera.height
    width = len(n_u)
    up = np.flatnonzero(yc < -1e-6)  # pixel rows looking above the horizon
    v = np.repeat(up, width)
    u = np.tile(np.arange(width), len(up))
    pixel = v * width + u
    rise = -yc[v] / n_u[u]  # height gained per horizontal metre along the ray
    t_low = (over.low - cam_h) / rise
    # Nothing yet (the sky to be) or something farther than the lowest the overhead can be: it may be in front.
    behind = z_depth[pixel] * n_u[u]
    open_ = (t_low < FAR_M) & ((behind == 0) | (behind > t_low))
    pixel, u, rise, t_low, behind = pixel[open_], u[open_], rise[open_], t_low[open_], behind[open_]
    t_high = np.minimum((over.high - cam_h) / rise, FAR_M)
    dx, dy = directions[u, 0:1], directions[u, 1:2]

    def above(t: np.ndarray) -> np.ndarray:
        """Per pixel (rows of t), whether its ray is above the underside at each horizontal distance t."""
        _, across = layout.to_rows(pose.x + t * dx, pose.y + t * dy)
        return cam_h + rise[:, None] * t >= underside(layout, across)

    steps = np.linspace(0.0, 1.0, MARCH_STEPS + 1)
    samples = t_low[:, None] + (t_high - t_low)[:, None] * steps[None, :]  # samples[:, 0] is below: h >= low
    crossed = above(samples)
    hit = crossed.any(axis=1)
    first = np.maximum(np.argmax(crossed, axis=1), 1)
    lo = np.take_along_axis(samples, first[:, None] - 1, 1)
    hi = np.take_along_axis(samples, first[:, None], 1)
    for _ in range(BISECTIONS):
        mid = (lo + hi) / 2
        over_mid = above(mid)
        hi, lo = np.where(over_mid, mid, hi), np.where(over_mid, lo, mid)
    t = hi[:, 0]
    a, across = layout.to_rows(pose.x + t * dx[:, 0], pose.y + t * dy[:, 0])
    inside = (a > layout.plants.a.min()) & (a < layout.plants.a.max())
    inside &= (across > layout.row_offsets[0]) & (across < layout.row_offsets[-1])
    texture = world.textures
    leaves = sample(texture.clumps, a / over.texel, across / over.texel) < over.density
    win = hit & inside & leaves & ((behind == 0) | (t < behind))
    pixel, t, a, across = pixel[win], t[win], a[win], across[win]
    z_depth[pixel] = (t / n_u[u[win]]).astype(np.float32)
    mask[pixel] = True
    if fragile is not None:
        fragile[pixel] = False
    rgb[pixel] = _shade(world, a, across, t)
    return pixel


def _shade(world, a: np.ndarray, across: np.ndarray, distance: np.ndarray) -> np.ndarray:
    """The canopy's underside: in its own shade, lit by the sky and what sunlight comes through the leaves."""
    look, tex = world.appearance, world.textures
    fine = sample(tex.leaves, a / 0.025, across / 0.025)
    _, _, sun_up = lighting.sun_direction(look)
    light = (look.ambient + UNDERSIDE_LIGHT * look.sunlight * sun_up) * (0.55 + 0.6 * fine)
    base = np.asarray(look.foliage, np.float32) * (1.0 + look.foliage_variation * (fine[:, None] - 0.5))
    return lighting.haze(base * light[:, None], look, distance).astype(np.float32)
