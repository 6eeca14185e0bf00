"""Vineyard geometry in row coordinates, and horizontal ray casting against the rows.

Row coordinates (a, across): `a` runs along the rows, `across` across them (positive to the left when facing
+a), with the midline of the central corridor at across = 0. Straight rows are lines of constant `across`;
curved rows are concentric circles, so the same description serves both and every row stays parallel to its
neighbours."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vinetrain.core.errors import VinetrainError
from vinetrain.world.camera import Pose

# Sub-metre plant features, in metres.
TRUNK_HALF_WIDTH = 0.035
POLE_HALF_WIDTH = 0.04
POLE_HEIGHT = 2.0
POLE_EVERY = 5  # plants between trellis poles
WIRE_HEIGHTS = (0.75, 1.15, 1.6)
WIRE_HALF_THICKNESS = 0.006
MAX_PLANT_HEIGHT = 2.1  # above every canopy, pole and wire: rays above it at a row can only see sky beyond


@dataclass(frozen=True)
class Plants:
    """Per-plant parameters of every row, concatenated row after row (sorted by `key`)."""

    key: np.ndarray  # row * ROW_KEY_STRIDE + a: one sorted array for all rows, for a single searchsorted
    row: np.ndarray
    a: np.ndarray  # centre along its row, metres
    half_length: np.ndarray  # canopy extent along the row from the centre
    bottom: np.ndarray  # canopy bottom height
    top: np.ndarray  # canopy top height
    thickness: np.ndarray  # canopy depth across the row
    density: np.ndarray  # share of the canopy envelope covered by leaves
    tint: np.ndarray  # (n, 3) multiplicative colour variation
    present: np.ndarray  # False for a missing plant (a gap in the row)
    pole_key: np.ndarray  # keys of the trellis poles (same encoding)


ROW_KEY_STRIDE = 1.0e5


@dataclass(frozen=True)
class RowStyle:
    """What stands in a row besides its canopy; the defaults are the vsp trellis's (vertical shoot positioning)."""

    name: str = "vsp"
    trunk_half_width: float = TRUNK_HALF_WIDTH
    pole_height: float = POLE_HEIGHT  # 0: no posts
    wire_heights: tuple[float, ...] = WIRE_HEIGHTS
    height_gain: float = 0.0  # how far the tallest plant may stand above a vsp row's (MAX_PLANT_HEIGHT)


@dataclass(frozen=True)
class Overhead:
    """The canopy spanning the corridors of a pergola or an orchard (vinetrain.world.overhead draws and paints it)."""

    low: float  # underside height under a row line, metres
    high: float  # underside height over a corridor's midline
    density: float  # share of the underside covered by leaves (the rest shows sky)
    texel: float  # metres per texel of the hole texture: the size of the gaps between leaves


@dataclass(frozen=True)
class Layout:
    """Rows side by side, `n_rows` of them, `spacing` apart, optionally curved with radius `curve_radius`.

    `curve_radius` > 0 bends the rows to the left (towards +across), < 0 to the right, None keeps them straight.
    """

    spacing: float
    n_rows: int
    length: float
    curve_radius: float | None
    row_offsets: np.ndarray  # across of each row centre line
    plants: Plants
    style: RowStyle = RowStyle()
    overhead: Overhead | None = None  # the canopy spanning the corridors (pergola, orchard); None: open sky

    @property
    def curved(self) -> bool:
        return self.curve_radius is not None

    # -- coordinate transforms -------------------------------------------------------------------------------
    def to_world(self, a: np.ndarray | float, across: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """(a, l) -> world (x, y)."""
        a, across = np.asarray(a, np.float64), np.asarray(across, np.float64)
        radius = self.curve_radius
        if radius is None:
            return a, across
        sign = np.sign(radius)
        theta = a / abs(radius)
        r = abs(radius) - sign * across
        return r * np.sin(theta), radius - sign * r * np.cos(theta)

    def to_rows(self, x: np.ndarray | float, y: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """World (x, y) -> (a, l)."""
        x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
        radius = self.curve_radius
        if radius is None:
            return x, y
        sign = np.sign(radius)
        r = np.hypot(x, y - radius)
        theta = np.arctan2(x, sign * (radius - y))
        return theta * abs(radius), sign * (abs(radius) - r)

    def heading(self, a: np.ndarray | float) -> np.ndarray:
        """Direction of travel along the rows at `a` (radians, world frame)."""
        a = np.asarray(a, np.float64)
        return a / self.curve_radius if self.curved else np.zeros_like(a)

    def corridor_midlines(self) -> np.ndarray:
        """l of the midline between each pair of neighbouring rows."""
        return (self.row_offsets[:-1] + self.row_offsets[1:]) / 2.0

    # -- ray casting -----------------------------------------------------------------------------------------
    def intersect(self, origin: tuple[float, float], direction: np.ndarray, max_distance: float) -> Hits:
        """All crossings of horizontal rays with the row centre lines, nearest first, per ray.

        `direction` is (n, 2) of unit vectors. Returns arrays of shape (n, m), m = hits kept per ray, with
        distance = inf where a ray has fewer hits.
        """
        ox, oy = origin
        dx, dy = direction[:, 0:1], direction[:, 1:2]
        radius = self.curve_radius
        if radius is None:
            with np.errstate(divide="ignore", invalid="ignore"):
                t = (self.row_offsets[None, :] - oy) / dy
            rows = np.broadcast_to(np.arange(self.n_rows), t.shape)
            sin_incidence = np.broadcast_to(np.abs(dy), t.shape)
        else:
            cx, cy = 0.0, radius
            radii = abs(radius) - np.sign(radius) * self.row_offsets  # (rows,)
            px, py = ox - cx, oy - cy
            b = dx * px + dy * py  # (n, 1)
            c = px * px + py * py - radii[None, :] ** 2
            disc = b * b - c
            root = np.sqrt(np.maximum(disc, 0.0))
            t = np.concatenate([-b - root, -b + root], axis=1)
            t[np.concatenate([disc, disc], axis=1) < 0] = np.inf
            rows = np.broadcast_to(np.tile(np.arange(self.n_rows), 2), t.shape)
            hx, hy = ox + t * dx, oy + t * dy
            radial_r = np.tile(radii, 2)[None, :]
            with np.errstate(invalid="ignore"):
                sin_incidence = np.abs(((hx - cx) * dx + (hy - cy) * dy) / radial_r)
        t = np.where((t > 1e-3) & (t < max_distance), t, np.inf)
        order = np.argsort(t, axis=1, kind="stable")
        t = np.take_along_axis(t, order, axis=1)
        keep = max(1, int(np.isfinite(t).sum(axis=1).max(initial=0)))
        order, t = order[:, :keep], t[:, :keep]
        rows = np.take_along_axis(np.asarray(rows), order, axis=1)
        sin_incidence = np.take_along_axis(np.asarray(sin_incidence), order, axis=1)
        hit_x = ox + np.where(np.isfinite(t), t, 0.0) * dx
        hit_y = oy + np.where(np.isfinite(t), t, 0.0) * dy
        a, _ = self.to_rows(hit_x, hit_y)
        if radius is not None:
            # Arc length along each row itself, so plant spacing is true on inner and outer rows alike.
            a = a * (abs(radius) - np.sign(radius) * self.row_offsets[rows]) / abs(radius)
        return Hits(distance=t, row=rows, a=a, sin_incidence=np.maximum(sin_incidence, 1e-3))

    def pose_on_midline(self, a: float, corridor: int | None = None, offset: float = 0.0, yaw_offset: float = 0.0):
        """A robot pose at `a` along a corridor (default the central one), `offset` metres left of its midline."""
        mids = self.corridor_midlines()
        across = mids[len(mids) // 2 if corridor is None else corridor] + offset
        x, y = self.to_world(a, across)
        return Pose(float(x), float(y), float(self.heading(a)) + yaw_offset)


@dataclass(frozen=True)
class Hits:
    distance: np.ndarray  # horizontal distance to the row centre line
    row: np.ndarray
    a: np.ndarray  # along-row coordinate of the hit, on that row
    sin_incidence: np.ndarray  # sine of the angle between ray and row


def make_layout(
    rng: np.random.Generator,
    spacing: float,
    plant_spacing: tuple[float, float],
    canopy_bottom: tuple[float, float],
    canopy_top: tuple[float, float],
    canopy_thickness: tuple[float, float],
    canopy_density: tuple[float, float],
    tint_variation: float,
    missing_share: float,
    n_rows: int = 12,
    length: float = 120.0,
    curve_radius: float | None = None,
    style: RowStyle = RowStyle(),
    overhead: Overhead | None = None,
) -> Layout:
    if n_rows < 2 or n_rows % 2:
        raise VinetrainError("n_rows must be even and at least 2 (the central corridor lies between two rows)")
    if curve_radius is not None and abs(curve_radius) <= spacing * n_rows / 2 + 1.0:
        raise VinetrainError(f"curve radius {curve_radius} m is too tight for {n_rows} rows {spacing:.2f} m apart")
    offsets = (np.arange(n_rows) - (n_rows - 1) / 2.0) * spacing + rng.uniform(-0.03, 0.03, n_rows)
    columns: dict[str, list[np.ndarray]] = {
        k: [] for k in ("key", "row", "a", "hl", "bot", "top", "th", "den", "tint", "pres")
    }
    pole_keys = []
    for row in range(n_rows):
        steps = rng.uniform(*plant_spacing, size=int(length / plant_spacing[0]) + 4)
        a = -10.0 + rng.uniform(0, plant_spacing[1]) + np.cumsum(steps)
        a = a[a < length + 10.0]
        n = len(a)
        gap = steps[:n]
        columns["key"].append(row * ROW_KEY_STRIDE + a)
        columns["row"].append(np.full(n, row))
        columns["a"].append(a)
        columns["hl"].append(gap * rng.uniform(0.5, 0.8, n))
        columns["bot"].append(rng.uniform(*canopy_bottom, n))
        columns["top"].append(rng.uniform(*canopy_top, n))
        columns["th"].append(rng.uniform(*canopy_thickness, n))
        columns["den"].append(rng.uniform(*canopy_density, n))
        columns["tint"].append(1.0 + rng.uniform(-tint_variation, tint_variation, (n, 3)))
        columns["pres"].append(rng.random(n) >= missing_share)
        between = np.arange(0, n - 1, POLE_EVERY)
        pole_keys.append(row * ROW_KEY_STRIDE + (a[between] + a[between + 1]) / 2)
    cat = {k: np.concatenate(v) for k, v in columns.items()}
    plants = Plants(
        key=cat["key"],
        row=cat["row"],
        a=cat["a"],
        half_length=cat["hl"],
        bottom=cat["bot"],
        top=cat["top"],
        thickness=cat["th"],
        density=cat["den"],
        tint=cat["tint"].astype(np.float32),
        present=cat["pres"],
        pole_key=np.concatenate(pole_keys),
    )
    return Layout(
        spacing=spacing, n_rows=n_rows, length=length, curve_radius=curve_radius, row_offsets=offsets, plants=plants,
        style=style, overhead=overhead,
    )
