"""Segmentation-to-proportional-control (SPC) of Aghi et al. (2021), as pure numpy functions and a small state machine.

One camera frame goes through (docs/paper.md, "Pipeline per camera frame t" and "SPC algorithm"):

    fuse -> depth_cut -> control_mask -> denoise_rows -> column sums -> free_clusters -> choose_cluster
         -> control_law -> EMA

Conventions, decided here because the paper leaves them open:

* Masks are boolean h x w arrays, True = vine (obstacle). Columns are indexed 0 .. w-1 and column j is the pixel
  centred at abscissa j, so a free cluster of columns [start, stop) covers [start - 0.5, stop - 0.5] and its centre
  is ``(start + stop - 1) / 2``. A fully free 224-wide frame therefore has x_c = 111.5, which matches Table II's
  centre-class mean (paper.TABLE2; a half-open convention, (start + stop) / 2, would put it at 112). The control law
  keeps the paper's ``d = x_c - w / 2``; the half-pixel bias that leaves is a yaw rate of 2e-5 w_max at w = 224.
* Minimum cluster length: the authors keep runs of more than 3 zero columns at w = 224, i.e. at least 4. We store
  that as a share of the width (``SPCConfig.min_cluster_share`` = 4 / 224) so that another width keeps the same
  angular size; ``SPCConfig.min_length(w)`` rounds it to whole columns (at least 1).
* Depth: a reading that is zero, negative or not finite is "no data" (the RealSense reports 0 beyond its range, for
  the sky, and for surfaces closer than its minimum range). Such pixels are cut, i.e. they count as far: looking
  down a row, the canopy without a reading is the far end of the row, beyond the camera's range, and keeping it
  would close the corridor at the vanishing point (measured in the simulator: with "no data = near" almost every
  frame had no free cluster). A vine closer than the minimum range (~0.2 m) would be missed, but by then the robot
  is in the canopy. The maximum is taken over valid readings only; a frame without any valid reading is not cut
  at all (no depth, no cut). The cut is a ratio to the maximum, so any unit works (metres or raw millimetres).
* EMA: it starts from out_0 = 0 (the robot is at rest), so the first commands ramp up from standstill instead of
  jumping to the first, possibly noisy, command.
* Blind frames are faults (beyond the paper's text, after the authors' code): a frame whose control mask (fused,
  depth-cut) holds no canopy at all, or whose chosen corridor is wider than ``SPCConfig.max_corridor_share`` of
  the width (the authors: 80%), gives no command. The paper's rules alone take a fully free frame as one cluster
  centred at 111.5 and drive straight at full speed: what a blind network, an over-exposed camera or the end of
  the row (every vine beyond the depth cut) looks like. On the synthetic vineyard's true masks the widest free run
  between two rows is 53-61 of 224 columns, a quarter of the frame.
* Faults (no usable cluster, or a blind frame): with ``on_fault="stop"`` the output is v_x = w_z = 0 and the EMA
  restarts from 0, so the robot stops and ramps up again from rest; with ``"hold"`` the last EMA output is
  repeated and the EMA is not updated (so a blind network under "hold" drives on at its last command: "stop" is
  the default of `control` and the ROS node). Either way the previous abscissa is kept, so that the next good
  frame can find its corridor again, and the mask still enters the fusion window (fusion comes before SPC).

`FusedController` holds what does not depend on the steering law (the fusion window, the depth cut, the control
law, the EMA, the faults); `SPCController` adds the free-cluster search, and `vinetrain.control.segmin` the
SegMin and SegMinD laws for rows whose canopy closes overhead.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal, get_args

import numpy as np

from vinetrain.core.errors import VinetrainError
from vinetrain.core.paper import DEPTH_FACTOR, EMA_ALPHA, FUSION_WINDOW, INPUT_SIZE, NOISE_FACTOR, V_MAX, W_MAX

# Authors' code: free runs of more than 3 columns at w = 224 are kept (>= 4 columns).
MIN_CLUSTER_COLUMNS = 4
# Authors' code: on the first frame, clusters with a column < 0.2 w or > 0.8 w touch the sides.
SIDE_SHARE = 0.2
# Authors' code: on later frames a cluster within +-2% of w of the previous abscissa continues the corridor.
NEIGHBOURHOOD_SHARE = 0.02
# Authors' code: a free corridor wider than 80% of w is the row's end or nothing seen, not a corridor.
MAX_CORRIDOR_SHARE = 0.8

# What the controller does on a fault (the module doc): the one declaration of the choice, which every setting of
# it (`control`, `simulate`, `ros-node`) takes as its type and is checked against.
FaultPolicy = Literal["stop", "hold"]
FAULT_POLICIES: tuple[FaultPolicy, ...] = get_args(FaultPolicy)
# The steering laws that share the fusion, the depth cut and the EMA: SPC here, SegMin and SegMinD in segmin.
Controller = Literal["spc", "segmin", "segmind"]
CONTROLLERS: tuple[Controller, ...] = get_args(Controller)


def _interval(lo: float, hi: float, lo_open: bool, hi_open: bool) -> str:
    def bound(v: float) -> str:
        return "inf" if math.isinf(v) else f"{v:g}"

    return f"{'(' if lo_open else '['}{bound(lo)}, {bound(hi)}{')' if hi_open else ']'}"


def _check_real(name: str, value: object, lo: float, hi: float, lo_open: bool, hi_open: bool) -> None:
    """Raise a VinetrainError naming the parameter unless lo </<= value </<= hi (NaN and bools are refused)."""
    allowed = _interval(lo, hi, lo_open, hi_open)
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise VinetrainError(f"spc: {name} must be a number in {allowed}, got {value!r}")
    v = float(value)
    above = v > lo if lo_open else v >= lo
    below = v < hi if hi_open else v <= hi
    if not (above and below):  # NaN fails both comparisons
        raise VinetrainError(f"spc: {name} {value!r} is outside {allowed}")


@dataclass(frozen=True)
class SPCConfig:
    """Parameters of the SPC controller; the defaults are the paper's (vinetrain.core.paper) and the authors' code.

    Shares are fractions of the image width w, so one config serves any frame size. `controller` picks the steering
    law (one of CONTROLLERS); SegMin and SegMinD use the fusion, depth, corridor-width and EMA parameters too.
    """

    controller: Controller = "spc"
    fusion_window: int = FUSION_WINDOW  # S: masks in the temporal union
    depth_factor: float = DEPTH_FACTOR  # l_depth: pixels at >= l_depth * max(depth) are cut
    noise_factor: float = NOISE_FACTOR  # rows with fewer vine pixels than this share of the fullest row are noise
    min_cluster_share: float = MIN_CLUSTER_COLUMNS / INPUT_SIZE  # shortest free run kept, as a share of w
    side_share: float = SIDE_SHARE  # first frame: clusters with a column < side w or > (1 - side) w are dropped
    # (SegMin and SegMinD: the bands they never search)
    neighbourhood_share: float = NEIGHBOURHOOD_SHARE  # later frames: a cluster this close to x_prev continues it
    max_corridor_share: float = MAX_CORRIDOR_SHARE  # a chosen corridor wider than this share of w is a fault
    ema_alpha: float = EMA_ALPHA  # a in out_t = out_{t-1} (1 - a) + cmd_t a
    v_max: float = V_MAX  # m/s
    w_max: float = W_MAX  # rad/s

    def __post_init__(self) -> None:
        if self.controller not in CONTROLLERS:
            raise VinetrainError(f"spc: controller {self.controller!r} is not one of {', '.join(CONTROLLERS)}")
        s = self.fusion_window
        if isinstance(s, bool) or not isinstance(s, int | np.integer) or s < 1:
            raise VinetrainError(f"spc: fusion_window {s!r} is outside [1, inf) (an integer number of masks)")
        _check_real("depth_factor", self.depth_factor, 0.0, 1.0, True, False)
        _check_real("noise_factor", self.noise_factor, 0.0, 1.0, False, False)
        _check_real("min_cluster_share", self.min_cluster_share, 0.0, 1.0, True, False)
        _check_real("side_share", self.side_share, 0.0, 0.5, False, True)
        _check_real("neighbourhood_share", self.neighbourhood_share, 0.0, 1.0, False, False)
        _check_real("max_corridor_share", self.max_corridor_share, 0.0, 1.0, True, False)
        if self.max_corridor_share < self.min_cluster_share:  # every corridor would be too short or too wide
            raise VinetrainError(f"spc: max_corridor_share {self.max_corridor_share!r} is below min_cluster_share "
                                 f"{self.min_cluster_share!r}: no corridor could be kept")
        _check_real("ema_alpha", self.ema_alpha, 0.0, 1.0, True, False)
        _check_real("v_max", self.v_max, 0.0, math.inf, True, True)
        _check_real("w_max", self.w_max, 0.0, math.inf, True, True)

    def min_length(self, width: int) -> int:
        """Shortest free cluster kept, in columns, at this width (4 at w = 224 with the defaults)."""
        return max(1, round(self.min_cluster_share * width))


@dataclass(frozen=True)
class Command:
    """The controller's answer to one frame.

    ``abscissa``, ``v_x_raw`` and ``w_z_raw`` are the SPC output before the EMA (None on a fault); ``v_x`` and
    ``w_z`` are what the robot should be sent (after the EMA, or the fault policy's output).
    """

    abscissa: float | None
    v_x_raw: float | None
    w_z_raw: float | None
    v_x: float
    w_z: float
    fault: bool


# ---------------------------------------------------------------------------------------------------------------
# Pure steps of the pipeline


def fuse(masks: Sequence[np.ndarray] | np.ndarray) -> np.ndarray:
    """Union of the given boolean masks (pass the last S), i.e. their sum > 0; a stacked S x h x w array works too."""
    if len(masks) == 0:
        raise VinetrainError("spc: fuse needs at least one mask")
    if isinstance(masks, np.ndarray):
        if masks.ndim != 3:
            raise VinetrainError(f"spc: fuse needs a stack of 2-D masks, got an array of shape {masks.shape}")
        return np.logical_or.reduce(masks, axis=0)
    shape = np.shape(masks[0])
    for m in masks:
        if np.shape(m) != shape:
            raise VinetrainError(f"spc: fuse needs masks of one shape, got {shape} and {np.shape(m)}")
    out = np.array(masks[0], dtype=bool)
    for m in masks[1:]:  # a loop over the <= S masks of the window, not over pixels
        np.logical_or(out, m, out=out)
    return out


def depth_limit(depth: np.ndarray, depth_factor: float = DEPTH_FACTOR) -> float | None:
    """The cut distance depth_factor * max(depth) over valid readings (> 0 and finite); None without any."""
    depth = np.asarray(depth)
    if not (np.issubdtype(depth.dtype, np.floating) or np.issubdtype(depth.dtype, np.integer)):
        raise VinetrainError(f"spc: depth must be a real-valued array, got dtype {depth.dtype}")
    valid = np.isfinite(depth) & (depth > 0)
    if not valid.any():
        return None
    return depth_factor * depth.max(where=valid, initial=0)


def depth_cut(depth: np.ndarray, depth_factor: float = DEPTH_FACTOR) -> np.ndarray:
    """Boolean h x w: True where the pixel is kept (0 < depth < depth_factor * max(depth)), False where it is cut.

    A pixel without a reading (depth 0, negative, NaN or inf) is cut, i.e. treated as far (see the module doc). The
    maximum is over valid readings only; with none at all nothing is cut.
    """
    depth = np.asarray(depth)
    limit = depth_limit(depth, depth_factor)
    if limit is None:
        return np.ones(depth.shape, dtype=bool)
    with np.errstate(invalid="ignore"):  # NaN readings compare False: cut
        return (depth > 0) & (depth < limit)


def control_mask(fused: np.ndarray, depth_mask: np.ndarray) -> np.ndarray:
    """X_ctrl = X_cum AND X_depthT: True = vine near enough to steer by."""
    if np.shape(fused) != np.shape(depth_mask):
        raise VinetrainError(f"spc: fused mask {np.shape(fused)} and depth mask {np.shape(depth_mask)} differ in shape")
    return np.logical_and(fused, depth_mask)


def _noise_rows(row_sums: np.ndarray, noise_factor: float) -> np.ndarray:
    """Rows whose vine count g is below noise_factor * max(g) (none when the frame is empty)."""
    return row_sums < noise_factor * row_sums.max(initial=0)


def _row_sums(x: np.ndarray) -> np.ndarray:
    # int32 accumulation of the uint8 view is twice as fast as bool.sum (which goes through int64)
    return np.asarray(x, dtype=bool).view(np.uint8).sum(axis=1, dtype=np.int32)


def denoise_rows(x_ctrl: np.ndarray, noise_factor: float = NOISE_FACTOR) -> np.ndarray:
    """X_ctrl with the rows whose sum g is below noise_factor * max(g) zeroed (a new array)."""
    x = np.asarray(x_ctrl, dtype=bool)
    if x.ndim != 2:
        raise VinetrainError(f"spc: denoise_rows needs a 2-D mask, got shape {x.shape}")
    return x & ~_noise_rows(_row_sums(x), noise_factor)[:, None]


def column_sums(x_ctrl: np.ndarray) -> np.ndarray:
    """c: vine pixels per column (int32, length w)."""
    x = np.asarray(x_ctrl, dtype=bool)
    return x.view(np.uint8).sum(axis=0, dtype=np.int32)


def free_clusters(column_sums: np.ndarray, min_length: int) -> np.ndarray:
    """Runs of zero columns at least min_length long, as a (K, 2) int array of [start, stop), left to right."""
    c = np.asarray(column_sums)
    if c.ndim != 1:
        raise VinetrainError(f"spc: free_clusters needs 1-D column sums, got shape {c.shape}")
    if isinstance(min_length, bool) or not isinstance(min_length, int | np.integer) or min_length < 1:
        raise VinetrainError(f"spc: min_length {min_length!r} is outside [1, inf) (columns)")
    # Padding with obstacle columns turns runs touching the borders into ordinary +1/-1 edges.
    padded = np.zeros(c.size + 2, dtype=np.int8)
    padded[1:-1] = c == 0
    edges = np.diff(padded)
    starts = np.flatnonzero(edges == 1)
    stops = np.flatnonzero(edges == -1)
    keep = stops - starts >= min_length
    return np.stack([starts[keep], stops[keep]], axis=1).astype(np.int64, copy=False)


def cluster_centre(cluster: np.ndarray | Sequence[int]) -> float:
    """Abscissa of a cluster [start, stop): the mean column index, (start + stop - 1) / 2."""
    start, stop = int(cluster[0]), int(cluster[1])
    return (start + stop - 1) / 2


def choose_cluster(
    clusters: np.ndarray, width: int, previous_abscissa: float | None, config: SPCConfig = SPCConfig()
) -> int | None:
    """Index of the corridor cluster in `clusters` (from free_clusters), or None for a fault (the caller then
    refuses a blind frame: no canopy, or the chosen cluster too wide, see too_wide).

    * no cluster: fault;
    * exactly one: that one, on the first frame too;
    * several, no previous abscissa (first frame): drop clusters with a column < side_share w or
      > (1 - side_share) w, take the longest of the rest (the leftmost on a tie); none left: fault;
    * several, with a previous abscissa: the cluster whose extent [start - 0.5, stop - 0.5] contains it, else the
      nearest one within neighbourhood_share w of it (the leftmost on a tie); none: fault.
    """
    clusters = np.asarray(clusters).reshape(-1, 2)
    k = len(clusters)
    if k == 0:
        return None
    if k == 1:
        return 0
    starts = clusters[:, 0].astype(np.float64)
    lasts = clusters[:, 1].astype(np.float64) - 1  # last free column index
    if previous_abscissa is None:
        side = config.side_share * width
        inner = (starts >= side) & (lasts <= width - side)
        if not inner.any():
            return None
        lengths = np.where(inner, lasts - starts + 1, -1)
        return int(np.argmax(lengths))
    x = float(previous_abscissa)
    # Distance from x to each cluster's pixel extent; 0 inside (clusters are disjoint, so at most one contains x).
    distance = np.maximum(np.maximum(starts - 0.5 - x, x - (lasts + 0.5)), 0.0)
    best = int(np.argmin(distance))
    return best if distance[best] <= config.neighbourhood_share * width else None


def too_wide(cluster: np.ndarray | Sequence[int], width: int, max_share: float = MAX_CORRIDOR_SHARE) -> bool:
    """Whether a cluster [start, stop) is wider than max_share of the width (180 or more of 224 columns at 0.8)."""
    return int(cluster[1]) - int(cluster[0]) > max_share * width


def control_law(abscissa: float, width: int, v_max: float = V_MAX, w_max: float = W_MAX) -> tuple[float, float]:
    """(v_x, w_z) from the corridor abscissa x_c: with d = x_c - w/2 and r = d^2 / (w/2)^2,
    v_x = v_max (1 - r) and w_z = -w_max r for d >= 0, +w_max r for d < 0.

    Right-hand rule, z up: free space left of the image centre (d < 0) gives w_z > 0, a left turn.
    """
    if width <= 0:
        raise VinetrainError(f"spc: width {width!r} must be positive")
    if not 0 <= abscissa <= width:  # NaN fails too
        raise VinetrainError(f"spc: abscissa {abscissa!r} is outside [0, {width}]")
    half = width / 2
    d = abscissa - half
    r = (d / half) ** 2
    w_z = -w_max * r if d >= 0 else w_max * r
    return v_max * (1.0 - r), w_z + 0.0  # + 0.0 turns -0.0 into 0.0


# ---------------------------------------------------------------------------------------------------------------
# The stateful controllers


class FusedController:
    """What every steering law shares: the last S masks, the depth cut, the previous abscissa and the EMA.

    ``step(mask, depth)`` takes one thresholded network mask (bool h x w, True = vine) and, optionally, the aligned
    depth (h x w, 0 = no data) and returns a Command. Same-shaped inputs never raise: any mask gives either a fault
    or 0 <= v_x <= v_max and |w_z| <= w_max. A mask of another shape than those in the window, or a depth of another
    shape than the mask, raises VinetrainError (call reset() between sequences of different sizes). A subclass
    supplies ``corridor``: the abscissa to steer to in a control mask that holds canopy, or None for a fault.
    """

    def __init__(self, config: SPCConfig = SPCConfig(), on_fault: FaultPolicy = "stop") -> None:
        if not isinstance(config, SPCConfig):
            raise VinetrainError(f"spc: config must be an SPCConfig, got {type(config).__name__}")
        if on_fault not in FAULT_POLICIES:
            raise VinetrainError(f"spc: on_fault {on_fault!r} is not one of {', '.join(FAULT_POLICIES)}")
        self.config = config
        self.on_fault: FaultPolicy = on_fault
        self.reset()

    def corridor(self, x_ctrl: np.ndarray, depth: np.ndarray | None) -> float | None:
        raise NotImplementedError

    def reset(self) -> None:
        """Forget everything: empty window, no previous abscissa, EMA at rest, counters at 0."""
        # Ring buffer of the last S masks, allocated on the first frame (its shape is the frame's).
        self._window: np.ndarray | None = None
        self._filled = 0
        self._next = 0
        self.previous_abscissa: float | None = None
        self.ema: tuple[float, float] = (0.0, 0.0)
        self.frames = 0
        self.faults = 0

    @property
    def fault_rate(self) -> float:
        """FR = faults / frames since the last reset (0 before any frame)."""
        return self.faults / self.frames if self.frames else 0.0

    @property
    def shape(self) -> tuple[int, int] | None:
        """Shape of the masks in the window, None while it is empty."""
        return None if self._window is None or self._filled == 0 else self._window.shape[1:]

    def _check(self, mask: np.ndarray, depth: np.ndarray | None) -> tuple[np.ndarray, np.ndarray | None]:
        mask = np.asarray(mask)
        if mask.ndim != 2 or mask.shape[0] == 0 or mask.shape[1] == 0:
            raise VinetrainError(f"spc: a mask must be a non-empty 2-D (h, w) array, got shape {mask.shape}")
        if mask.dtype != bool:
            mask = mask != 0
        shape = self.shape
        if shape is not None and mask.shape != shape:
            raise VinetrainError(
                f"spc: mask shape {mask.shape} differs from {shape} of the masks in the fusion window "
                "(call reset() before a sequence of another size)"
            )
        if depth is not None:
            depth = np.asarray(depth)
            if depth.shape != mask.shape:
                raise VinetrainError(f"spc: depth shape {depth.shape} differs from mask shape {mask.shape}")
            if not (np.issubdtype(depth.dtype, np.floating) or np.issubdtype(depth.dtype, np.integer)):
                raise VinetrainError(f"spc: depth must be a real-valued array, got dtype {depth.dtype}")
        return mask, depth

    def _push(self, mask: np.ndarray) -> np.ndarray:
        """Put the mask in the window and return the union of the window."""
        s = self.config.fusion_window
        if self._window is None or self._window.shape[1:] != mask.shape:
            self._window = np.zeros((s, *mask.shape), dtype=bool)
        # Copy rather than keep a reference: a caller may reuse its mask buffer for the next frame.
        np.copyto(self._window[self._next], mask)
        self._next = (self._next + 1) % s
        self._filled = min(self._filled + 1, s)
        return fuse(self._window[: self._filled])

    def step(self, mask: np.ndarray, depth: np.ndarray | None = None) -> Command:
        """One frame: fuse, cut by depth (if given), find the corridor, control law, EMA."""
        mask, depth = self._check(mask, depth)  # before any state change, so a refused frame changes nothing
        cfg = self.config
        width = mask.shape[1]
        x = self._push(mask)
        if depth is not None:
            x = control_mask(x, depth_cut(depth, cfg.depth_factor))
        # No canopy at all: seeing nothing is no evidence of a corridor (see the module doc).
        abscissa = self.corridor(x, depth) if x.any() else None
        self.frames += 1
        if abscissa is None:
            return self._fault()
        self.previous_abscissa = abscissa
        v_raw, w_raw = control_law(abscissa, width, cfg.v_max, cfg.w_max)
        a = cfg.ema_alpha
        v_prev, w_prev = self.ema
        # Clipped only against last-bit rounding: a convex mix of in-range values is in range.
        v = min(max(v_prev * (1 - a) + v_raw * a, 0.0), cfg.v_max)
        w = min(max(w_prev * (1 - a) + w_raw * a, -cfg.w_max), cfg.w_max)
        self.ema = (v, w)
        return Command(abscissa=abscissa, v_x_raw=v_raw, w_z_raw=w_raw, v_x=v, w_z=w, fault=False)

    def _fault(self) -> Command:
        self.faults += 1
        if self.on_fault == "stop":
            self.ema = (0.0, 0.0)  # the robot stops; the next good frame ramps up from rest
        v, w = self.ema
        return Command(abscissa=None, v_x_raw=None, w_z_raw=None, v_x=v, w_z=w, fault=True)


class SPCController(FusedController):
    """SPC: the centre of the free run of columns that continues the corridor (module doc)."""

    def corridor(self, x_ctrl: np.ndarray, depth: np.ndarray | None) -> float | None:
        cfg, width = self.config, x_ctrl.shape[1]
        x = denoise_rows(x_ctrl, cfg.noise_factor)
        clusters = free_clusters(column_sums(x), cfg.min_length(width))
        chosen = choose_cluster(clusters, width, self.previous_abscissa, cfg)
        if chosen is None or too_wide(clusters[chosen], width, cfg.max_corridor_share):
            return None
        return cluster_centre(clusters[chosen])
