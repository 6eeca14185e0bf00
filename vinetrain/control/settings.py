"""The controller's settings as the commands take them (`control`, `control-eval`, `simulate`, `ros-node`): the
runtime of the network, the steering law, the mask threshold and the SPC parameters (shared by SegMin and SegMinD),
each with its help text, built into an SPCConfig, which checks their ranges. `record` is what the commands write
into their outputs, so that a drive can be replayed exactly."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

from vinetrain.control.spc import FAULT_POLICIES, MAX_CORRIDOR_SHARE, MIN_CLUSTER_COLUMNS, SPCConfig
from vinetrain.core import paper
from vinetrain.core.config import at_least, in_range, one_of, setting, to_dict
from vinetrain.core.parallel import check_threads
from vinetrain.runtime.predictor import RUNTIMES


@dataclass(frozen=True)
class SPCSettings:
    runtime: Literal["auto", "onnxruntime", "openvino", "openvino-bf16"] = setting(
        "auto", "Where an ONNX --model runs: auto (OpenVINO on the CPU where it is installed, the faster one; "
        "else ONNX Runtime), onnxruntime, openvino (OpenVINO on the CPU, float ops in fp32; an INT8 file of "
        "`export --int8 --quantizer nncf` runs faster than FP32 there) or openvino-bf16 (float ops in bf16, on "
        "CPUs with AMX or AVX512-BF16); OpenVINO: pip install 'vinetrain[openvino]'.")
    threads: int | None = setting(None, "CPU threads of the network's runtime (unset: the runtime's default, one "
                                  "per core). Fewer leave cores to decoding: 640x480 frames on 2 cores run faster "
                                  "under `control` with 1 (docs/benchmarks.md).")
    controller: Literal["spc", "segmin", "segmind"] = setting(
        "spc", "Steering law: spc (the free corridor, Aghi et al.), segmin or segmind (the thinnest near canopy, "
        "plain or weighted by nearness, Navone et al.: for pergolas and orchards, where the canopy closes "
        "overhead; docs/controller.md).")
    threshold: float | None = setting(None, "Mask threshold on the network's probabilities (unset: the model's "
                                      "own, from training or the ONNX file's metadata; the paper's "
                                      f"{paper.SEG_THRESHOLD}).")
    fusion_window: int = setting(paper.FUSION_WINDOW, "S: masks in the temporal union.")
    depth_factor: float = setting(paper.DEPTH_FACTOR, "l_depth: pixels at or beyond this share of the frame's "
                                  "farthest reading are cut.")
    noise_factor: float = setting(paper.NOISE_FACTOR, "Mask rows with fewer vine pixels than this share of the "
                                  "fullest row are noise.")
    min_cluster_share: float = setting(MIN_CLUSTER_COLUMNS / paper.INPUT_SIZE, "Shortest free run of columns "
                                       "kept, as a share of the width (4 of 224 columns).")
    max_corridor_share: float = setting(MAX_CORRIDOR_SHARE, "A corridor wider than this share of the width is a "
                                        "fault (the row's end, or nothing seen), as is a frame without canopy.")
    ema_alpha: float = setting(paper.EMA_ALPHA, "a of the EMA: out_t = out_(t-1) (1 - a) + cmd_t a.")
    v_max: float = setting(paper.V_MAX, "Top linear speed, m/s.")
    w_max: float = setting(paper.W_MAX, "Top yaw rate, rad/s.")

    def __post_init__(self) -> None:
        one_of("controller settings", "runtime", self.runtime, RUNTIMES)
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
        return SPCConfig(controller=self.controller, fusion_window=self.fusion_window, depth_factor=self.depth_factor,
                         noise_factor=self.noise_factor, min_cluster_share=self.min_cluster_share,
                         max_corridor_share=self.max_corridor_share, ema_alpha=self.ema_alpha, v_max=self.v_max,
                         w_max=self.w_max)


@dataclass(frozen=True)
class ControlSettings(SPCSettings):
    on_fault: Literal["stop", "hold"] = setting("stop", f"On a fault (no usable corridor, or a blind frame): "
                                                f"{' or '.join(FAULT_POLICIES)} (stop: zero velocity; hold: repeat "
                                                "the last command).")
