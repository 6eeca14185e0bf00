"""Segmentation models by name. Every model maps N x 3 x H x W images in [0, 1] to N x 1 x H x W logits.

Logits, not probabilities, so that training can use the numerically stable BCE-with-logits; everything that
needs the paper's sigmoid output (evaluation, runtime, export) applies it through `WithSigmoid`. Each model has a
`backbone` whose state-dict keys, after `backbone_state_prefix()`, are torchvision's MobileNetV3-Large
`features.*` keys, and a `taps` tuple naming the layers its head reads.

This file holds only the names, so that settings and the runtime can list them where torch is not installed;
the networks are built by `vinetrain.model.registry`.
"""

from typing import Literal, get_args

ModelName = Literal["paper", "paper-fine", "lraspp"]  # the one declaration of the choice
MODEL_NAMES: tuple[ModelName, ...] = get_args(ModelName)
DEFAULT_MODEL: ModelName = "paper"
