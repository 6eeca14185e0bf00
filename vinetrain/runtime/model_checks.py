"""What the pipeline needs of an ONNX model, checked when the model is loaded, before the first frame.

Every command that runs a model feeds it float32 RGB frames N x 3 x H x W at its input size and reads one
probability map N x 1 x H x W (vinetrain.runtime.predictor). A model of another layout (channels last, two input
channels, one output channel per class) would otherwise fail inside ONNX Runtime at the first frame, or run and
give wrong figures; and where the size recorded by `vinetrain export` and the declared input disagree, neither
can be trusted.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol, TypeGuard

from vinetrain.core.errors import VinetrainError

FEEDS = "float32 N x 3 x H x W (RGB, channels first)"
READS = "one float map N x 1 x H x W at the input's size (the canopy probability)"
FLOAT_OUTPUTS = ("tensor(float)", "tensor(float16)", "tensor(double)")

Dim = int | str | None  # as ONNX Runtime declares a dimension: fixed, named (symbolic) or unknown


class Declared(Protocol):
    """An input or output as ONNX Runtime declares it (onnxruntime.NodeArg): read-only."""

    @property
    def name(self) -> str: ...
    @property
    def type(self) -> str: ...
    @property
    def shape(self) -> Sequence[Dim]: ...


@dataclass(frozen=True)
class ModelFit:
    input_name: str
    input_size: tuple[int, int]  # (height, width)
    single_batch: bool  # the batch dimension is fixed at 1, so a batch goes in frame by frame


def _fixed(dim: Dim) -> TypeGuard[int]:
    return isinstance(dim, int) and dim > 0


def _shape(shape: Sequence[Dim]) -> str:
    return " x ".join("?" if dim is None else str(dim) for dim in shape)


def _names(declared: Sequence[Declared]) -> str:
    return ", ".join(repr(d.name) for d in declared)


def _input_problem(kind: str, shape: Sequence[Dim]) -> str | None:
    if kind != "tensor(float)":
        return "not float32"
    if len(shape) != 4:
        return f"{len(shape)} dimensions, not 4"
    if shape[1] != 3:
        if shape[3] == 3:
            return "channels last (N x H x W x C)"
        return f"{shape[1]} channels, not 3" if _fixed(shape[1]) else "a channel count that is not fixed at 3"
    if _fixed(shape[0]) and shape[0] != 1:
        return f"a batch fixed at {shape[0]} (vinetrain feeds a batch of any size: the dimension must be 1 or free)"
    return None


def _recorded_size(metadata: Mapping[str, Any], source: str) -> tuple[int, int] | None:
    recorded = metadata.get("input_size")
    if recorded is None:
        return None
    if not (isinstance(recorded, list) and len(recorded) == 2
            and all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in recorded)):
        raise VinetrainError(f"{source}: its vinetrain metadata records input_size {recorded!r}, not [height, "
                             "width] in pixels; re-export the model with `vinetrain export`")
    return recorded[0], recorded[1]


def _input_size(shape: Sequence[Dim], metadata: Mapping[str, Any], what: str, source: str) -> tuple[int, int]:
    height, width = shape[2], shape[3]
    declared = (height, width) if _fixed(height) and _fixed(width) else None
    recorded = _recorded_size(metadata, source)
    if recorded is not None and declared is not None and recorded != declared:
        raise VinetrainError(f"{what}, but its vinetrain metadata records the input size {recorded[0]} x "
                             f"{recorded[1]} (H x W); the two must agree: re-export the model with `vinetrain export`")
    size = recorded or declared
    if size is None:
        raise VinetrainError(f"{what}: no fixed height and width, and no vinetrain metadata recording the size it "
                             "was trained at; export it at a fixed input size (as `vinetrain export` does)")
    return size


def _output_problem(kind: str, shape: Sequence[Dim], size: tuple[int, int]) -> str | None:
    if kind not in FLOAT_OUTPUTS:
        return "not a float map"
    if len(shape) != 4:
        return f"{len(shape)} dimensions, not 4"
    if shape[1] != 1:
        return f"{shape[1]} channels (one per class?), not 1" if _fixed(shape[1]) else "a channel count not fixed at 1"
    height, width = shape[2:]
    if _fixed(height) and _fixed(width) and (height, width) != size:
        return f"{height} x {width}, not the input's {size[0]} x {size[1]}"
    return None


def check_model(inputs: Sequence[Declared], outputs: Sequence[Declared], metadata: Mapping[str, Any],
                source: str) -> ModelFit:
    """The input name, size and batch rule of a model whose inputs and outputs fit the pipeline; a model that
    does not fit raises VinetrainError naming `source`, what is wrong and what the pipeline needs."""
    if len(inputs) != 1:
        raise VinetrainError(f"{source}: the model has {len(inputs)} inputs ({_names(inputs)}); vinetrain feeds "
                             f"one, {FEEDS}")
    model_input = inputs[0]
    shape = list(model_input.shape)
    what = f"{source}: its input {model_input.name!r} is {model_input.type} {_shape(shape)}"
    problem = _input_problem(model_input.type, shape)
    if problem is not None:
        raise VinetrainError(f"{what}: {problem}; vinetrain feeds {FEEDS}")
    size = _input_size(shape, metadata, what, source)
    if len(outputs) != 1:
        raise VinetrainError(f"{source}: the model has {len(outputs)} outputs ({_names(outputs)}); vinetrain "
                             f"reads {READS}")
    output = outputs[0]
    problem = _output_problem(output.type, list(output.shape), size)
    if problem is not None:
        raise VinetrainError(f"{source}: its output {output.name!r} is {output.type} {_shape(output.shape)}: "
                             f"{problem}; vinetrain reads {READS}")
    return ModelFit(model_input.name, size, shape[0] == 1)
