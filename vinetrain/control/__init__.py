"""Row-following control: the SPC (segmentation to proportional control) controller of Aghi et al. (2021).

Pure numpy, no model and no file I/O: `SPCController.step(mask, depth)` turns one thresholded segmentation mask
(and optionally the aligned depth) into a `Command` (v_x, w_z); the pipeline's steps are also public functions.
See `vinetrain.control.spc` for the conventions (abscissa, zero depth, blind frames, EMA start, faults).
"""

from vinetrain.control.spc import (
    FAULT_POLICIES,
    Command,
    FaultPolicy,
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
    "FAULT_POLICIES",
    "Command",
    "FaultPolicy",
    "SPCConfig",
    "SPCController",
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
