"""What an exported file says about itself, stored as JSON under one key of the ONNX metadata_props.

    format, vinetrain (version), model (architecture), input_size [H, W], input, normalization, output,
    threshold, precision (fp32 | fp16 | int8), fp16_mode (weights | full | null), quantizer (onnxruntime | nncf |
    null), macs (multiply-accumulates per frame), opset, dynamic_batch,
    optimized, simplified, source {path, sha256, val_metrics}, parity {max_abs_diff, mask_iou, frames, ...}

`vinetrain.runtime.metadata` parses it, for the input size, the threshold and the precision.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import onnx

from vinetrain.core.errors import VinetrainError
from vinetrain.core.model_files import describe_file
from vinetrain.runtime.metadata import KEY, parse_metadata

FORMAT = "vinetrain-onnx-1"


def set_metadata(model: onnx.ModelProto, metadata: dict[str, Any]) -> onnx.ModelProto:
    kept = [p for p in model.metadata_props if p.key != KEY]
    del model.metadata_props[:]
    model.metadata_props.extend(kept)
    entry = model.metadata_props.add()
    entry.key, entry.value = KEY, json.dumps({"format": FORMAT, **metadata}, sort_keys=False)
    return model


def get_metadata(model: onnx.ModelProto) -> dict[str, Any]:
    """The vinetrain metadata of a model, or {} for an ONNX file written by another tool."""
    stored = next((prop.value for prop in model.metadata_props if prop.key == KEY), None)
    return parse_metadata(stored, "the model")


def read_metadata(path: str | Path) -> dict[str, Any]:
    """The vinetrain metadata of an ONNX file, read without its weights."""
    path = Path(path)
    if not path.is_file():
        raise VinetrainError(f"{path}: ONNX file not found")
    try:
        model = onnx.load(str(path), load_external_data=False)
    except Exception as exc:  # onnx raises DecodeError and others for files that are not ONNX
        # protobuf's DecodeError says nothing a user can act on; what the file holds does.
        raise VinetrainError(f"{path}: not an ONNX model: {describe_file(path)}") from exc
    return get_metadata(model)


def sha256_of(path: str | Path) -> str:
    digest = hashlib.sha256()
    with Path(path).open("rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()
