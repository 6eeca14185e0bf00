"""The controller's settings as the commands take them (`control`, `control-eval`, `simulate`, `ros-node`): the
runtime of the network, the steering law, the mask threshold and the SPC parameters (shared by SegMin and SegMinD),
each with its help text, built into an SPCConfig, which checks their ranges. `record` is what the commands write
into their outputs, so that a drive can be replayed exactly.

A setting of SPCConfig's is one of its fields of the same name here, with SPCConfig's default: `spc()` passes every
such field by name, so a new controller parameter is a field of SPCConfig, the code that uses it and a field
here. SPCConfig's fields that are not settings are the authors' constants (FIXED)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, ClassVar

from vinetrain.control.spc import FAULT_POLICIES, Controller, FaultPolicy, SPCConfig
from vinetrain.core import paper
from vinetrain.core.config import at_least, check_choices, in_range, setting, to_dict
from vinetrain.core.parallel import check_threads
from vinetrain.runtime.predictor import Runtime

DEFAULT = SPCConfig()
# SPCConfig's fields that stay the authors' values: which clusters touch the sides on the first frame, and how near
# the previous abscissa a cluster continues the corridor.
FIXED = frozenset({"side_share", "neighbourhood_share"})


@dataclass(frozen=True)
class SPCSettings:
    source: ClassVar[str] = "controller settings"  # what an error names; a command's own settings name theirs

    runtime: Runtime = setting(
        "auto", "Where an ONNX --model runs: auto (OpenVINO on the CPU where it is installed, the faster one; "
        "else ONNX Runtime), onnxruntime, openvino (OpenVINO on the CPU, float ops in fp32; an INT8 file of "
        "`export --int8 --quantizer nncf` runs faster than FP32 there) or openvino-bf16 (float ops in bf16, on "
        "CPUs with AMX or AVX512-BF16); OpenVINO: pip install 'vinetrain[openvino]'.")
    threads: int | None = setting(None, "CPU threads of the network's runtime (unset: the runtime's default, one "
                                  "per core). Fewer leave cores to decoding frames: when that pays, see "
                                  "docs/benchmarks.md#controller-and-per-frame-loop.")
    controller: Controller = setting(
        DEFAULT.controller, "Steering law: spc (the free corridor, Aghi et al.), segmin or segmind (the thinnest "
        "near canopy, plain or weighted by nearness, Navone et al.: for pergolas and orchards, where the canopy "
        "closes overhead; docs/controller.md).")
    threshold: float | None = setting(None, "Mask threshold on the network's probabilities (unset: the model's "
                                      "own, from training or the ONNX file's metadata; the paper's "
                                      f"{paper.SEG_THRESHOLD}).")
    fusion_window: int = setting(DEFAULT.fusion_window, "S: masks in the temporal union.")
    depth_factor: float = setting(DEFAULT.depth_factor, "l_depth: pixels at or beyond this share of the frame's "
                                  "farthest reading are cut.")
    noise_factor: float = setting(DEFAULT.noise_factor, "Mask rows with fewer vine pixels than this share of the "
                                  "fullest row are noise.")
    min_cluster_share: float = setting(DEFAULT.min_cluster_share, "Shortest free run of columns kept, as a share "
                                       "of the width (4 of 224 columns).")
    max_corridor_share: float = setting(DEFAULT.max_corridor_share, "A corridor wider than this share of the width "
                                        "is a fault (the row's end, or nothing seen), as is a frame without "
                                        "canopy.")
    ema_alpha: float = setting(DEFAULT.ema_alpha, "a of the EMA: out_t = out_(t-1) (1 - a) + cmd_t a.")
    v_max: float = setting(DEFAULT.v_max, "Top linear speed, m/s.")
    w_max: float = setting(DEFAULT.w_max, "Top yaw rate, rad/s.")

    def __post_init__(self) -> None:
        check_choices(self.source, self)
        if self.threads is not None:
            at_least("controller settings", "threads", self.threads, 1)
            check_threads("controller settings", self.threads)
        if self.threshold is not None:
            in_range("controller settings", "threshold", self.threshold, 0.0, 1.0, low_open=True, high_open=True)
        self.spc()  # SPCConfig checks every range

    def record(self, threshold: float | None) -> dict[str, Any]:
        """The settings as an output records them, with the threshold the masks were cut at (the model's own when
        unset; None for given masks): as YAML or JSON, `--config` takes them back."""
        return {**to_dict(self), "threshold": threshold}

    def spc(self) -> SPCConfig:
        return SPCConfig(**{name: getattr(self, name) for name in spc_settings()})


@dataclass(frozen=True)
class ControlSettings(SPCSettings):
    on_fault: FaultPolicy = setting("stop", f"On a fault (no usable corridor, or a blind frame): "
                                    f"{' or '.join(FAULT_POLICIES)} (stop: zero velocity; hold: repeat the last "
                                    "command).")


def spc_settings() -> list[str]:
    """The fields of SPCConfig that are settings: all but FIXED."""
    return [field.name for field in dataclasses.fields(SPCConfig) if field.name not in FIXED]
