"""Settings of a training job (`vinetrain train --config FILE`); defaults are the paper's."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from vinetrain import paper
from vinetrain.model import DEFAULT_MODEL


@dataclass(frozen=True)
class TrainConfig:
    model: str = DEFAULT_MODEL  # a name of vinetrain.model.MODELS
    pretrained: str = "imagenet"  # 'imagenet', 'none' or a path to a state-dict file
    freeze_backbone_epochs: int = paper.EPOCHS  # the paper trains the head only; lower it to fine-tune all
    epochs: int = paper.EPOCHS
    batch_size: int = paper.BATCH_SIZE  # global: split across processes under torchrun
    optimizer: Literal["rmsprop", "adam"] = "rmsprop"
    lr: float = paper.LEARNING_RATE
    weight_decay: float = 0.0
    scheduler: Literal["none", "cosine"] = "none"
    loss: Literal["iou", "bce_iou"] = "iou"
    patience: int = paper.PATIENCE  # epochs without a lower validation loss before stopping
    threshold: float = paper.SEG_THRESHOLD  # for the validation IoU and pixel accuracy
    # MobileNetV3's BatchNorm momentum is 0.01 (Keras' 0.99): fine for fine-tuning, but from scratch with few
    # steps its running statistics lag far behind the weights and validation sees a different network.
    bn_momentum: float | None = None  # None keeps the model's own
    augment: bool = True
    seed: int = 0
    workers: int = 0  # DataLoader worker processes
    # PyTorch CPU threads for this process (None: its default, one per core). On a shared machine one thread
    # per process is far faster than two fighting for a busy core.
    threads: int | None = None
    max_minutes: float | None = None  # wall-clock budget: no epoch starts that would end past it
    amp: bool = True  # mixed precision, CUDA only
    channels_last: bool = True  # NHWC tensors: faster convs on CUDA and, for this network, ~2x on CPU too
