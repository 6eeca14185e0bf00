"""vinetrain: training and export pipeline for vineyard-row canopy segmentation (Aghi et al., 2021)."""

__version__ = "0.1.0"
