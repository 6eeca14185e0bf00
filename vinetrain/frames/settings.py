"""Settings of `vinetrain extract-frames`: which frames are kept, in what format, and, for a bag, which topics.

The one place their values are checked: the video and bag readers take an ExtractSettings and check nothing of
it again.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from vinetrain.core import paper
from vinetrain.core.config import at_least, check_choices, in_range, setting

ImageFormat = Literal["jpg", "png"]
SOURCE = "extract-frames"


@dataclass(frozen=True)
class ExtractSettings:
    every: int = setting(paper.FRAME_STRIDE, "Keep one frame in EVERY (the paper: 25 at 30 FPS).")
    format: ImageFormat = setting("jpg", "Image format of the frames.")
    rgb_topic: str | None = setting(None, "Bag only: colour topic (default: /camera/color/image_raw, a RealSense "
                                    "Color_0 stream or the only rgb8/bgr8 image topic).")
    depth_topic: str | None = setting(None, "Bag only: depth topic, aligned to colour (default: "
                                      "/camera/aligned_depth_to_color/image_raw, /camera/depth/image_rect_raw, a "
                                      "RealSense Depth_0 stream or the only 16UC1/32FC1 image topic).")
    max_skew_ms: float = setting(50.0, "Bag only: skip a colour frame without a depth frame stamped within this "
                                 "many ms.")

    def __post_init__(self) -> None:
        at_least(SOURCE, "every", self.every, 1)
        check_choices(SOURCE, self)
        in_range(SOURCE, "max_skew_ms", self.max_skew_ms, 0.0, math.inf, high_open=True)
