"""Write polygons as VIA 2 projects, as the VIA 2 application saves them (`vinetrain synth`, `pre-annotate`), and as
COCO JSON, CVAT for images 1.1 XML and Label Studio tasks (`pre-annotate --format`), so that a team corrects them
in its own tool. Every region carries `source` = model where the format has region attributes."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class AnnotatedImage:
    filename: str  # relative to the images folder, as VIA stores it
    size_bytes: int
    polygons: Sequence[np.ndarray]  # each (N, 2) of x, y pixel coordinates
    label: str = "vine"
    width: int = 0  # pixels; COCO, CVAT and Label Studio files need them
    height: int = 0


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


def _shoelace(polygon: np.ndarray) -> float:
    x, y = polygon[:, 0], polygon[:, 1]
    return float(abs(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y)) / 2)


def coco_json(images: Sequence[AnnotatedImage], source: str) -> dict:
    """A COCO object-detection dict: one category per label, one polygon annotation per polygon, with the
    attribute `source` (CVAT's COCO import reads `attributes`)."""
    labels = sorted({image.label for image in images})
    category = {label: index + 1 for index, label in enumerate(labels)}
    annotations: list[dict[str, object]] = []
    for image_id, image in enumerate(images, 1):
        for polygon in image.polygons:
            (x0, y0), (x1, y1) = polygon.min(axis=0), polygon.max(axis=0)
            annotations.append({
                "id": len(annotations) + 1, "image_id": image_id, "category_id": category[image.label],
                "segmentation": [[float(v) for v in polygon.reshape(-1)]], "area": _shoelace(polygon),
                "bbox": [float(x0), float(y0), float(x1 - x0), float(y1 - y0)], "iscrowd": 0,
                "attributes": {"source": source},
            })
    return {
        "info": {"description": "vinetrain pre-annotate"},
        "images": [{"id": i, "file_name": image.filename, "width": image.width, "height": image.height}
                   for i, image in enumerate(images, 1)],
        "annotations": annotations,
        "categories": [{"id": category[label], "name": label, "supercategory": ""} for label in labels],
    }


def cvat_xml(images: Sequence[AnnotatedImage], source: str) -> str:
    """CVAT for images 1.1 XML: one <polygon> per polygon, with <attribute name="source">."""
    root = ET.Element("annotations")
    ET.SubElement(root, "version").text = "1.1"
    for image_id, image in enumerate(images):
        element = ET.SubElement(root, "image", id=str(image_id), name=image.filename, width=str(image.width),
                                height=str(image.height))
        for polygon in image.polygons:
            points = ";".join(f"{x:g},{y:g}" for x, y in polygon)
            shape = ET.SubElement(element, "polygon", label=image.label, source="auto", occluded="0",
                                  points=points, z_order="0")
            ET.SubElement(shape, "attribute", name="source").text = source
    ET.indent(root)
    return '<?xml version="1.0" encoding="utf-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def labelstudio_tasks(images: Sequence[AnnotatedImage], model_version: str) -> list[dict]:
    """Label Studio tasks with the polygons as `predictions` (Label Studio's pre-annotations), in percent of the
    image, for a labelling config of <Image name="image"> and <PolygonLabels name="label" toName="image">."""
    tasks = []
    for task_id, image in enumerate(images, 1):
        scale = np.array([100.0 / image.width, 100.0 / image.height])
        results = [{"id": f"p{task_id}_{index}", "type": "polygonlabels", "from_name": "label", "to_name": "image",
                    "original_width": image.width, "original_height": image.height, "image_rotation": 0,
                    "value": {"points": (polygon * scale).tolist(), "polygonlabels": [image.label]}}
                   for index, polygon in enumerate(image.polygons)]
        tasks.append({"id": task_id, "data": {"image": image.filename},
                      "predictions": [{"model_version": model_version, "result": results}]})
    return tasks
