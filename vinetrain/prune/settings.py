"""Settings of `vinetrain prune`: apart from the pruner, so the CLI reads them where torch is not installed."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from vinetrain.core.config import check_choices, in_range, setting
from vinetrain.core.errors import VinetrainError

SOURCE = "prune settings"


@dataclass(frozen=True)
class PruneSettings:
    method: Literal["structured", "unstructured"] = setting("structured", "structured (channels, faster) or "
                                                            "unstructured (zeros, same speed on dense runtimes).")
    ratio: float = setting(0.3, "Share of channels (structured, rounded by round_to; the report gives the share "
                           "removed) or of conv weights (unstructured) to remove.")
    finetune_epochs: int = setting(0, "Epochs of fine-tuning on --data after pruning (0: none).")
    finetune_lr: float | None = setting(None, "Fine-tuning learning rate (unset: the source run's).")
    # 16: ONNX Runtime's x86 kernels work on blocks of 16 channels (NCHWc with AVX-512), so other counts are
    # padded; measured on the demo, ratio 0.3: latency 0.65 x the unpruned network with 16, 0.76 x with 8.
    round_to: int = setting(16, "Structured: keep channel counts multiples of this, at least one per layer (a "
                            "ratio that needs fewer channels is refused).")
    latency_runs: int = setting(100, "ONNX Runtime runs timed for the report's latency (0: skip).")

    def __post_init__(self) -> None:
        check_choices(SOURCE, self)
        in_range(SOURCE, "ratio", self.ratio, 0.0, 1.0, low_open=True, high_open=True)
        if self.finetune_epochs < 0 or self.round_to < 1 or self.latency_runs < 0:
            raise VinetrainError(f"{SOURCE}: finetune_epochs and latency_runs must be >= 0 and round_to >= 1 "
                                 f"(got {self.finetune_epochs}, {self.latency_runs}, {self.round_to})")
        if self.finetune_lr is not None:
            in_range(SOURCE, "finetune_lr", self.finetune_lr, 0.0, 10.0, low_open=True)
