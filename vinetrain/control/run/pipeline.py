"""The per-frame pipeline of the paper: RGB-D frame -> network -> thresholded mask -> SPC -> (v_x, w_z).

    rgb (any size) --resize to the network's input (area)--> network --> probabilities > threshold --> mask
    depth (same size as rgb) --resize (nearest)--> depth at the mask's size
    controller.step(mask, depth) --> Command      (SPC, SegMin or SegMinD: SPCConfig.controller)

The controller sees the paper's 224 x 224 masks whatever the camera's resolution, so its parameters (cluster
length, neighbourhood) mean the same pixels as in the paper. `vinetrain control`, `control-eval`, `simulate` and
the ROS node all run frames through `FramePipeline`.

A frame's work is split where a reader thread can take the first part: `prepare` (resizing, scaling: numpy and
OpenCV, which release the GIL) needs no state, `step_prepared` (network, controller) runs in frame order.
`step` is the two in one.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from vinetrain.control.segmin import SegMinController, SegMinDController
from vinetrain.control.spc import Command, FaultPolicy, FusedController, SPCConfig, SPCController
from vinetrain.core.errors import VinetrainError
from vinetrain.runtime.predictor import Predictor
from vinetrain.runtime.preprocess import to_network_input

CONTROLLER_CLASSES: dict[str, type[FusedController]] = {
    "spc": SPCController, "segmin": SegMinController, "segmind": SegMinDController,
}


def make_controller(config: SPCConfig = SPCConfig(), on_fault: FaultPolicy = "stop") -> FusedController:
    """The controller that `config.controller` names, with its state at rest."""
    return CONTROLLER_CLASSES[config.controller](config, on_fault)


def resize_nearest(image: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Depth or a mask at `size` (height, width): nearest neighbour, since averaging across an edge invents values."""
    height, width = size
    if image.shape[:2] == (height, width):
        return image
    resized = cv2.resize(image.astype(np.float32), (width, height), interpolation=cv2.INTER_NEAREST)
    return resized.astype(image.dtype) if image.dtype == bool else resized


@dataclass(frozen=True)
class PreparedFrame:
    """A frame at the network's input size: `batch` 1 x 3 x H x W float32 in [0, 1] (None for a given mask),
    `mask` H x W bool (a given mask, or None), `depth` H x W metres or None."""
    batch: np.ndarray | None
    mask: np.ndarray | None
    depth: np.ndarray | None


class FramePipeline:
    """Network (or given masks) + the controller, one frame at a time, with the controller's state across frames."""

    def __init__(self, predictor: Predictor | None, config: SPCConfig = SPCConfig(), on_fault: FaultPolicy = "stop",
                 mask_size: tuple[int, int] | None = None, threshold: float | None = None) -> None:
        """`threshold` on the network's probabilities: None takes the model's own."""
        self.predictor = predictor
        self.threshold = None if predictor is None else predictor.threshold if threshold is None else threshold
        self.controller = make_controller(config, on_fault)
        if predictor is not None:
            height, width = predictor.input_size
            self.mask_size: tuple[int, int] = (height, width)
        else:
            from vinetrain.core import paper

            self.mask_size = mask_size or (paper.INPUT_SIZE, paper.INPUT_SIZE)

    def prepare(self, rgb: np.ndarray | None, depth: np.ndarray | None = None,
                mask: np.ndarray | None = None) -> PreparedFrame:
        """The stateless part of a frame's work: `rgb` for the network (or a given `mask`) and `depth` resized to
        the mask size. Safe to run in another thread than `step_prepared`."""
        if (rgb is None) == (mask is None):
            raise VinetrainError("a frame is an RGB image for the network or a given mask, not both or neither")
        if mask is not None:
            return PreparedFrame(None, resize_nearest(np.asarray(mask, dtype=bool), self.mask_size),
                                 self._small_depth(depth))
        if self.predictor is None:
            raise VinetrainError("no network to segment with: this pipeline takes masks")
        assert rgb is not None  # exactly one of rgb and mask, checked above
        _check_depth(rgb.shape[:2], depth)
        return PreparedFrame(to_network_input(rgb, self.mask_size), None, self._small_depth(depth))

    def segment_prepared(self, frame: PreparedFrame) -> np.ndarray:
        """The frame's mask: the network's probabilities above the threshold, or the given mask."""
        if frame.batch is None:
            assert frame.mask is not None  # a frame without a batch carries its given mask
            return frame.mask
        assert self.predictor is not None  # prepare makes a batch only for a network
        return self.predictor.predict(frame.batch)[0, 0] > self.threshold

    def control(self, mask: np.ndarray, depth: np.ndarray | None) -> Command:
        """The controller's step on a mask and depth at the mask size; the state carries to the next frame."""
        return self.controller.step(mask, depth)

    def step_prepared(self, frame: PreparedFrame) -> tuple[Command, np.ndarray]:
        mask = self.segment_prepared(frame)
        return self.control(mask, frame.depth), mask

    def segment(self, rgb: np.ndarray) -> np.ndarray:
        """The thresholded network output (True = vine) at the network's input size."""
        return self.segment_prepared(self.prepare(rgb))

    def step(self, rgb: np.ndarray, depth: np.ndarray | None = None) -> tuple[Command, np.ndarray]:
        return self.step_prepared(self.prepare(rgb, depth))

    def step_mask(self, mask: np.ndarray, depth: np.ndarray | None = None) -> tuple[Command, np.ndarray]:
        """The controller on a given mask (the network's thresholded output, or a mask from disk), resized to the
        mask size."""
        return self.step_prepared(self.prepare(None, depth, mask))

    def _small_depth(self, depth: np.ndarray | None) -> np.ndarray | None:
        return resize_nearest(depth, self.mask_size) if depth is not None else None

    def reset(self) -> None:
        self.controller.reset()


def _check_depth(rgb_shape: tuple[int, int], depth: np.ndarray | None) -> None:
    if depth is not None and depth.shape[:2] != rgb_shape:
        raise VinetrainError(f"depth is {depth.shape[1]}x{depth.shape[0]} but its RGB frame is "
                             f"{rgb_shape[1]}x{rgb_shape[0]}: the depth must be aligned to the colour stream")
