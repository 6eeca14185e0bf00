"""Settings of a training job (`vinetrain train --config FILE` or `--KEY VALUE`, or those of the run it resumes);
defaults are the paper's."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from vinetrain.core import paper
from vinetrain.core.config import SettingsInput, at_least, check_choices, from_mapping, in_range, setting
from vinetrain.core.errors import VinetrainError
from vinetrain.model import DEFAULT_MODEL, ModelName

SOURCE = "train config"
PRETRAIN_SETTINGS_FILE = "pretrain.yaml"  # in the folder of a `vinetrain pretrain` job


@dataclass(frozen=True)
class TrainConfig:
    model: ModelName = setting(DEFAULT_MODEL, "Network (paper: the paper's Lite R-ASPP head; paper-fine: the same "
                               "with a 1/4-resolution classifier, a sharper mask).")
    pretrained: str = setting("imagenet", "Initial weights: imagenet (torchvision's backbone, downloaded once), "
                              "none, a state-dict file (its backbone), or a vinetrain checkpoint of the same model "
                              "(the whole network: how `vinetrain pretrain`'s pretrained.pt is fine-tuned).")
    freeze_backbone_epochs: int = setting(paper.EPOCHS, "Epochs that train the head only before all layers "
                                          "train (the paper trains the head only).")
    epochs: int = setting(paper.EPOCHS, "Maximum epochs.")
    batch_size: int = setting(paper.BATCH_SIZE, "Global batch size (split across processes under torchrun).")
    optimizer: Literal["rmsprop", "adam"] = setting("rmsprop", "rmsprop (the paper's) or adam.")
    lr: float = setting(paper.LEARNING_RATE, "Learning rate.")
    weight_decay: float = setting(0.0, "Weight decay of the optimizer.")
    scheduler: Literal["none", "cosine"] = setting("none", "Learning-rate schedule: none or cosine (over epochs).")
    loss: Literal["iou", "bce_iou"] = setting("iou", "iou (the paper's soft IoU) or bce_iou (BCE + soft IoU).")
    patience: int = setting(paper.PATIENCE, "Epochs without a lower validation loss before early stopping.")
    threshold: float = setting(paper.SEG_THRESHOLD, "Threshold on the sigmoid output for validation IoU.")
    # MobileNetV3's BatchNorm momentum is 0.01 (Keras' 0.99): fine for fine-tuning, but from scratch with few
    # steps its running statistics lag far behind the weights and validation sees a different network.
    bn_momentum: float | None = setting(None, "BatchNorm momentum (unset: the model's own, 0.01).")
    ema_epochs: float | None = setting(None, "Time constant, in epochs, that an exponential moving average of "
                                       "the weights, updated after every step (torchvision's --model-ema), grows "
                                       "to: before, a warm-up keeps it at about a ninth of the steps run, so it "
                                       "takes over after 9 x ema_epochs epochs. The average is what is validated, "
                                       "early-stopped on and saved; unset: the weights as trained.")
    augment: bool = setting(True, "Flips, zoom and roll, and wide colour, light and noise changes on training "
                                  "images.")
    seed: int = setting(0, "Seed of the initial weights, shuffling, dropout and augmentation.")
    workers: int = setting(0, "DataLoader worker processes (0: load in the training process).")
    threads: int | None = setting(None, "PyTorch CPU threads; 0: the cores free before each epoch (usable cores "
                                  "minus those busy over half a second), decided again every epoch; unset: "
                                  "PyTorch's default, one per core.")
    max_minutes: float | None = setting(None, "Wall-clock budget of one invocation: no epoch starts that would "
                                        "end past it.")
    amp: bool = setting(True, "Mixed precision on CUDA (ignored on the CPU).")
    channels_last: bool = setting(True, "NHWC tensors: faster convs on CUDA and, for this network, on CPU too.")

    def __post_init__(self) -> None:
        check_choices(SOURCE, self)
        for name in ("epochs", "batch_size", "patience"):
            at_least(SOURCE, name, getattr(self, name), 1)
        for name in ("freeze_backbone_epochs", "workers"):
            at_least(SOURCE, name, getattr(self, name), 0)
        in_range(SOURCE, "lr", self.lr, 0.0, 10.0, low_open=True)
        at_least(SOURCE, "weight_decay", self.weight_decay, 0.0)
        in_range(SOURCE, "threshold", self.threshold, 0.0, 1.0, low_open=True, high_open=True)
        if self.bn_momentum is not None:
            in_range(SOURCE, "bn_momentum", self.bn_momentum, 0.0, 1.0, low_open=True)
        if self.ema_epochs is not None:
            in_range(SOURCE, "ema_epochs", self.ema_epochs, 0.0, float("inf"), low_open=True)
        if self.threads is not None:
            at_least(SOURCE, "threads", self.threads, 0)
        if self.max_minutes is not None:
            in_range(SOURCE, "max_minutes", self.max_minutes, 0.0, float("inf"), low_open=True)


def resolve_config(settings: TrainConfig | SettingsInput | None,
                   resume: str | Path | None) -> tuple[TrainConfig, dict[str, Any] | None]:
    """The job's TrainConfig and, when resuming, the checkpoint it continues from. A resumed run keeps its own
    config, changed only where `settings`, then a SettingsInput (what a command was given), says so."""
    if resume is None:
        if isinstance(settings, SettingsInput):
            return settings.build(), None
        return settings if settings is not None else TrainConfig(), None
    if isinstance(settings, TrainConfig):
        raise VinetrainError("resume: a resumed run keeps its own config; give only the settings to change (a "
                             "SettingsInput of TrainConfig)")
    if settings is not None and settings.path is not None:
        raise VinetrainError("--config with --resume: a resumed run keeps its own config; override single options")
    # Here, not at the top: the settings are read where torch is not installed (the CLI builds its options).
    from vinetrain.model.checkpoint import load_checkpoint

    if not (Path(resume) / "last.pt").is_file() and (Path(resume) / PRETRAIN_SETTINGS_FILE).is_file():
        raise VinetrainError(f"--resume {resume}: a pretraining job's folder, not a run folder of `vinetrain "
                             f"train`; continue it with `vinetrain pretrain --out {resume} --resume`")
    checkpoint = load_checkpoint(Path(resume) / "last.pt")
    given = {k: v for k, v in (settings.overrides if settings is not None else {}).items() if v is not None}
    stored_model = checkpoint["config"].get("model")
    if given.get("model", stored_model) != stored_model:
        raise VinetrainError(f"--resume {resume}: the run trains {stored_model!r}; it cannot switch models")
    stored_optimizer = checkpoint["config"].get("optimizer")
    if given.get("optimizer", stored_optimizer) != stored_optimizer:
        raise VinetrainError(f"--resume {resume}: the run's optimizer is {stored_optimizer!r}, whose state it "
                             "continues; it cannot switch optimizers")
    return from_mapping(TrainConfig, {**checkpoint["config"], **given}, f"{resume}/last.pt + command line"), checkpoint
