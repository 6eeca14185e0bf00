"""Label Studio's JSON export: a list of tasks, each with `data` (the image's URL or path) and `annotations`
(older exports: `completions`; tasks to import: `predictions`, what `pre-annotate` writes), each with a `result`
list.

Results: polygonlabels (`value.points`, [x, y] in percent of the image), rectanglelabels (`value.x`, `y`, `width`,
`height` in percent, `rotation` in degrees about the top-left corner), keypointlabels (a point) and brushlabels
(`value.rle`, vinetrain.annotations.rle), all sized by `original_width` and `original_height`. The image is the file
the task's first `data` value names, by its name alone (an upload's path or URL is Label Studio's). Every annotation
of a task counts (its predictions only when it has none); each region carries the attribute `label` (the first of
its labels).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import PurePosixPath
from typing import Any, TypeGuard
from urllib.parse import unquote, urlparse

import numpy as np

from vinetrain.annotations.rle import labelstudio_decode
from vinetrain.annotations.via import Bitmap, ImageAnnotation, Point, Polygon, Region, Shape, ViaFile
from vinetrain.core.errors import VinetrainError

KINDS = ("polygonlabels", "rectanglelabels", "keypointlabels", "brushlabels")


def is_labelstudio(data: object) -> TypeGuard[list[Any]]:
    return isinstance(data, list) and bool(data) and all(
        isinstance(task, dict) and "data" in task and ({"annotations", "completions", "predictions"} & task.keys())
        for task in data)


def parse_labelstudio(data: list, source: str) -> ViaFile:
    images = []
    for number, task in enumerate(data):
        where = f"{source}: task {task.get('id', number + 1)}"
        values = list(task["data"].values()) if isinstance(task["data"], dict) else []
        if not values or not isinstance(values[0], str):
            raise VinetrainError(f"{where}: data names no image")
        filename = PurePosixPath(unquote(urlparse(values[0]).path)).name
        regions = []
        for annotation in task.get("annotations") or task.get("completions") or task.get("predictions") or []:
            results = annotation.get("result", []) if isinstance(annotation, dict) else None
            if not isinstance(results, list):
                raise VinetrainError(f"{where}: an annotation without a result list")
            for index, result in enumerate(results):
                if isinstance(result, dict) and result.get("type") in KINDS:
                    spot = f"{where}, result {result.get('id', index + 1)}"
                    labels = result.get("value", {}).get(result["type"]) or [""]
                    regions.append(Region(_shape(result, spot), result["type"], {"label": str(labels[0])}, filename,
                                          str(result.get("id", index))))
        images.append(ImageAnnotation(filename, tuple(regions)))
    return ViaFile(source, "labelstudio", tuple(images))


def _shape(result: Mapping[str, Any], where: str) -> Shape:
    value = result.get("value")
    try:
        width, height = float(result["original_width"]), float(result["original_height"])
        if not isinstance(value, dict) or not (width > 0 and height > 0):
            raise ValueError("no value, or no image size")
        kind = result["type"]
        if kind == "brushlabels":
            if value.get("format", "rle") != "rle":
                raise ValueError(f"brush format {value.get('format')!r}, not rle")
            return Bitmap(labelstudio_decode(value["rle"], int(height), int(width)))
        scale = np.array([width, height]) / 100.0
        if kind == "polygonlabels":
            points = np.asarray(value["points"], dtype=np.float64).reshape(-1, 2) * scale
            if len(points) < 3 or not np.isfinite(points).all():
                raise ValueError("a polygon needs 3 points or more")
            return Polygon(points)
        x, y = float(value["x"]) * scale[0], float(value["y"]) * scale[1]
        if kind == "keypointlabels":
            return Point(x, y)
        w, h = float(value["width"]) * scale[0], float(value["height"]) * scale[1]
        angle = math.radians(float(value.get("rotation", 0) or 0))
        corners = np.array([[0, 0], [w, 0], [w, h], [0, h]])
        turn = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
        return Polygon(corners @ turn.T + [x, y])
    except VinetrainError as exc:
        raise VinetrainError(f"{where}: {exc}") from None
    except (KeyError, TypeError, ValueError) as exc:
        raise VinetrainError(f"{where}: unreadable {result.get('type')} ({exc})") from None
