"""Size and cost of a model: parameters, multiply-accumulates at the paper's input size, tap layers."""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast

import torch
from torch.utils.flop_counter import FlopCounterMode

from vinetrain.core import paper
from vinetrain.model.registry import build_model


@dataclass(frozen=True)
class ModelInfo:
    name: str
    parameters: int
    macs: int  # at input_size x input_size
    input_size: int
    taps: tuple[str, ...]


def count_parameters(model: torch.nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


def count_macs(model: torch.nn.Module, height: int, width: int) -> int:
    """Multiply-accumulates of one forward pass: FlopCounterMode counts 2 FLOPs per MAC of convs and matmuls
    (element-wise ops, pooling and resizing are not counted, as in the usual MAC figures)."""
    model.eval()
    with torch.no_grad(), FlopCounterMode(display=False) as counter:
        model(torch.zeros(1, 3, height, width))
    return counter.get_total_flops() // 2


def model_info(name: str, input_size: int = paper.INPUT_SIZE) -> ModelInfo:
    model = build_model(name)
    return ModelInfo(
        name=name,
        parameters=count_parameters(model),
        macs=count_macs(model, input_size, input_size),
        input_size=input_size,
        taps=tuple(cast(tuple[str, ...], model.taps)),  # every registered model names its taps (vinetrain.model)
    )
