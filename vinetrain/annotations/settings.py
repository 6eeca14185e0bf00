"""Settings of `vinetrain annotate-refine`: the mixture's (RefineSettings) and how the labels become rough masks,
one object, so that a config file sets any of them (`workers` too)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from vinetrain.annotations.labels import parse_label_filter
from vinetrain.annotations.refine import RefineSettings
from vinetrain.core.config import at_least, in_range, setting


@dataclass(frozen=True)
class AnnotateSettings(RefineSettings):
    """Settings of `vinetrain annotate-refine`: the mixture's (RefineSettings), and how the labels become rough
    masks and who computes them."""

    refine: bool = setting(True, "Refine the rough masks with a Gaussian mixture, or keep them as drawn.")
    labels: list[str] = setting(help="Keep only regions whose attribute KEY has VALUE, as KEY=VALUE (e.g. "
                                "type=vine; checkboxes count when ticked). Values of one key are alternatives, "
                                "different keys must all match.", factory=list)
    shared: bool = setting(False, "Fit one mixture on all images (one site) instead of one per image.")
    line_width: float = setting(10.0, "Width in pixels that polylines and lines are drawn with.")
    point_radius: float | None = setting(None, "Draw point regions as discs of this radius in pixels (unset: "
                                         "points are skipped).")
    workers: int = setting(1, "Worker processes, one image at a time each (0: all cores).")
    preview: bool = setting(False, "Also write previews/IMAGE.jpg: refined mask over the image.")

    def __post_init__(self) -> None:
        super().__post_init__()
        source = "annotate-refine settings"
        in_range(source, "line_width", self.line_width, 0.0, math.inf, low_open=True, high_open=True)
        if self.point_radius is not None:
            in_range(source, "point_radius", self.point_radius, 0.0, math.inf, low_open=True, high_open=True)
        at_least(source, "workers", self.workers, 0)
        parse_label_filter(self.labels)  # a malformed KEY=VALUE before any image is read
