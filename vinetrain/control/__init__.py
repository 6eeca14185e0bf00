"""Row-following control: the SPC (segmentation to proportional control) controller of Aghi et al. (2021), and
SegMin and SegMinD (Navone et al. 2023, 2024) for rows whose canopy closes overhead (`vinetrain.control.segmin`).

Pure numpy, no model and no file I/O: `SPCController.step(mask, depth)` turns one thresholded segmentation mask
(and optionally the aligned depth) into a `Command` (v_x, w_z); the pipeline's steps are also public functions.
See `vinetrain.control.spc` for the conventions (abscissa, zero depth, blind frames, EMA start, faults).
`vinetrain.control.settings` holds their settings as the commands take them; `vinetrain.control.run` runs them on
frames with a network, and over files (`control`, `control-eval`).
"""

from vinetrain.control.segmin import SegMinController, SegMinDController
from vinetrain.control.spc import (
    CONTROLLERS,
    FAULT_POLICIES,
    Command,
    FaultPolicy,
    FusedController,
    SPCConfig,
    SPCController,
    choose_cluster,
    cluster_centre,
    column_sums,
    control_law,
    control_mask,
    denoise_rows,
    depth_cut,
    free_clusters,
    fuse,
    too_wide,
)

__all__ = [
    "CONTROLLERS",
    "FAULT_POLICIES",
    "Command",
    "FaultPolicy",
    "FusedController",
    "SPCConfig",
    "SPCController",
    "SegMinController",
    "SegMinDController",
    "choose_cluster",
    "cluster_centre",
    "column_sums",
    "control_law",
    "control_mask",
    "denoise_rows",
    "depth_cut",
    "free_clusters",
    "fuse",
    "too_wide",
]
