# Mask refinement of `vinetrain annotate-refine --config configs/refine.yaml` (vinetrain.annotations.refine.RefineSettings).
# These are the defaults, measured on the synthetic vineyard with scripts/eval_refine.py; options on the command
# line override them.
components: 5        # Gaussian components; the authors used 2
color_space: rgb     # rgb, hsv or lab
covariance: full     # full, tied, diag or spherical (the authors: full)
n_init: 1            # initialisations per fit, the best kept (the authors: 5)
sample: 10000        # pixels each mixture is fitted on
cleanup: 0           # disc diameter of a morphological opening + closing after refinement; 0 = off
grow_steps: 10       # rounds of edge growth into the blurred outline (0 = off)
grow_level: 0.25     # excess green a joining pixel needs, from the background's median (0) to the canopy's (1)
seed: 0
