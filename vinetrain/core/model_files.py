"""What a model file holds, told from its first bytes without torch or onnx: `describe_file` says what a file
refused as a model holds (an ONNX file named .pt, a checkpoint named .onnx), for the checkpoint loader and the
ONNX one alike, so the runtime can say it on a robot where torch is not installed."""

from __future__ import annotations

import zipfile
from pathlib import Path

_LEGACY_TORCH_MAGIC = b"\x80\x02"  # torch.save before the zip format: a pickle, protocol 2
# An ONNX ModelProto as ONNX writers serialise it: field 1 (ir_version, a small varint) first, then another
# ModelProto field: producer name or version, domain, model version, doc string, graph, opset import, metadata.
_ONNX_IR_TAG = 0x08
_ONNX_NEXT_TAGS = frozenset({0x12, 0x1A, 0x22, 0x28, 0x32, 0x3A, 0x42, 0x72})


def _head(path: Path, size: int = 512) -> bytes:
    with path.open("rb") as handle:
        return handle.read(size)


def is_torch_file(path: Path) -> bool:
    if not zipfile.is_zipfile(path):
        return _head(path, 2) == _LEGACY_TORCH_MAGIC
    try:
        with zipfile.ZipFile(path) as archive:
            return any(name.endswith("data.pkl") for name in archive.namelist())
    except zipfile.BadZipFile:  # an end record that looks right over a damaged directory
        return False


def is_onnx_file(path: str | Path) -> bool:
    """Whether the file starts as an ONNX model does (a cheap look at its first bytes, not a validation)."""
    head = _head(Path(path), 3)
    return len(head) == 3 and head[0] == _ONNX_IR_TAG and 0 < head[1] < 0x80 and head[2] in _ONNX_NEXT_TAGS


def describe_file(path: str | Path) -> str:
    """What a model file that is not of the expected kind holds, in words a user can act on."""
    path = Path(path)
    size = path.stat().st_size
    if size == 0:
        return "the file is empty (0 bytes): an interrupted copy or download?"
    if is_torch_file(path):
        return "it is a PyTorch file; commands that take a model read checkpoints by their .pt suffix"
    if is_onnx_file(path):
        return "it looks like an ONNX model; commands that take a model read ONNX files by their .onnx suffix"
    if zipfile.is_zipfile(path):
        return "it is a zip archive but not a PyTorch file (no data.pkl inside)"
    head = _head(path)
    try:
        text = head.decode("utf-8")
    except UnicodeDecodeError:
        return f"it is a binary file of {size} bytes that is neither a PyTorch nor an ONNX model"
    first = text.strip().splitlines()[0][:60] if text.strip() else ""
    return f"it is a text file (starts with {first!r}), not a model"
