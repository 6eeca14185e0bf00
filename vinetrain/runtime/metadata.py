"""What a model file says about itself: the JSON `vinetrain export` stores in an ONNX file, and the threshold of
a checkpoint or an ONNX file. Read here only, with one error policy: a file of another tool has no such JSON
and reads as {}; a file whose vinetrain JSON is damaged is refused, since its input size and threshold would be
guesses.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

from vinetrain.core import paper
from vinetrain.core.errors import VinetrainError

KEY = "vinetrain"  # metadata_props key of the JSON that `vinetrain export` writes


def parse_metadata(text: str | None, source: str) -> dict[str, Any]:
    """The metadata dict from the stored JSON text (None: the file has no vinetrain metadata)."""
    if text is None:
        return {}
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise VinetrainError(f"{source}: its {KEY!r} metadata is not valid JSON ({exc.msg}); re-export the model "
                             "with `vinetrain export`") from exc
    if not isinstance(value, dict):
        raise VinetrainError(f"{source}: its {KEY!r} metadata is not a JSON object; re-export the model with "
                             "`vinetrain export`")
    return value


def session_metadata(session, source: str) -> dict[str, Any]:  # noqa: ANN001 (an onnxruntime.InferenceSession)
    return parse_metadata(session.get_modelmeta().custom_metadata_map.get(KEY), source)


def onnx_threshold(metadata: Mapping[str, Any]) -> float:
    """The threshold an exported file carries; the paper's for files of other tools."""
    return float(metadata.get("threshold", paper.SEG_THRESHOLD))


def checkpoint_threshold(checkpoint: Mapping[str, Any]) -> float:
    """The threshold the checkpoint's network was validated at (its training config); the paper's when absent."""
    return float(checkpoint.get("config", {}).get("threshold", paper.SEG_THRESHOLD))
