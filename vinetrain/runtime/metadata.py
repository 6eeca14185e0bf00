"""What a model file says about itself: the JSON `vinetrain export` stores in an ONNX file, and the threshold of
a checkpoint or an ONNX file. Read here only, with one error policy: a file of another tool has no such JSON
and reads as {}; a file whose vinetrain JSON is damaged is refused, since its input size and threshold would be
guesses.
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Mapping
from typing import Any

from vinetrain.core import paper
from vinetrain.core.errors import VinetrainError, VinetrainWarning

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


def warn_foreign(metadata: Mapping[str, Any], source: str, input_size: tuple[int, int]) -> None:
    """A file of another tool runs on assumptions; said once, at load, since if they are wrong every frame is
    silently wrong (all faults, in `control`)."""
    if not metadata:
        warnings.warn(f"{source}: no vinetrain metadata (not a file of `vinetrain export`), so it is assumed to take "
                      f"{input_size[1]}x{input_size[0]} RGB in [0, 1] and give canopy probabilities, cut at the "
                      f"paper's threshold {paper.SEG_THRESHOLD}; if its masks come out empty or full, it does not",
                      VinetrainWarning, stacklevel=3)


def onnx_threshold(metadata: Mapping[str, Any]) -> float:
    """The threshold an exported file carries; the paper's for files of other tools."""
    return float(metadata.get("threshold", paper.SEG_THRESHOLD))


def checkpoint_threshold(checkpoint: Mapping[str, Any]) -> float:
    """The threshold the checkpoint's network was validated at (its training config); the paper's when absent."""
    return float(checkpoint.get("config", {}).get("threshold", paper.SEG_THRESHOLD))
