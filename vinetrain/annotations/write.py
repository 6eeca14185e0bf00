"""Write VIA 2 project files, as the VIA 2 application saves them (used by `vinetrain synth`)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class AnnotatedImage:
    filename: str  # relative to the images folder, as VIA stores it
    size_bytes: int
    polygons: Sequence[np.ndarray]  # each (N, 2) of x, y pixel coordinates
    label: str = "vine"


def via2_project(images: Sequence[AnnotatedImage], project_name: str = "vinetrain") -> dict:
    """A VIA 2 project dict: `_via_settings`, `_via_img_metadata` keyed by filename + size, `_via_attributes`.

    Every polygon carries the region attribute `type` = label, so a class filter (`--label type=vine`) applies.
    """
    metadata = {}
    for image in images:
        regions = [
            {
                "shape_attributes": {
                    "name": "polygon",
                    "all_points_x": [int(round(x)) for x in polygon[:, 0]],
                    "all_points_y": [int(round(y)) for y in polygon[:, 1]],
                },
                "region_attributes": {"type": image.label},
            }
            for polygon in image.polygons
        ]
        metadata[f"{image.filename}{image.size_bytes}"] = {
            "filename": image.filename,
            "size": image.size_bytes,
            "regions": regions,
            "file_attributes": {},
        }
    return {
        "_via_settings": {
            "ui": {
                "annotation_editor_height": 25,
                "annotation_editor_fontsize": 0.8,
                "leftsidebar_width": 18,
                "image_grid": {
                    "img_height": 80,
                    "rshape_fill": "none",
                    "rshape_fill_opacity": 0.3,
                    "rshape_stroke": "yellow",
                    "rshape_stroke_width": 2,
                    "show_region_shape": True,
                    "show_image_policy": "all",
                },
                "image": {
                    "region_label": "__via_region_id__",
                    "region_color": "__via_default_region_color__",
                    "region_label_font": "10px Sans",
                    "on_image_annotation_editor_placement": "NEAR_REGION",
                },
            },
            "core": {"buffer_size": 18, "filepath": {}, "default_filepath": ""},
            "project": {"name": project_name},
        },
        "_via_img_metadata": metadata,
        "_via_attributes": {
            "region": {
                "type": {
                    "type": "dropdown",
                    "description": "class",
                    "options": {"vine": ""},
                    "default_options": {"vine": True},
                },
            },
            "file": {},
        },
    }
