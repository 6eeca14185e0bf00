"""`vinetrain ros-node`: the controller as a ROS node, as the paper ran it on its Jackal.

RGB and aligned depth topics in (sensor_msgs/Image or CompressedImage), geometry_msgs/Twist out at `rate` Hz,
computed by the same per-frame pipeline as `vinetrain control` (`FramePipeline`): the latest colour frame and the
depth frame nearest to it in time. Zero velocity is published on a fault, and when no new colour frame arrived
for `watchdog` seconds (the camera stopped or its driver died): the robot stops rather than drive on an old
command. The thresholded mask can be published as a mono8 sensor_msgs/Image for RViz.

`NodeCore` holds the logic and knows nothing of ROS, so it is tested without it; `run_ros1` (rospy) and `run_ros2`
(rclpy) only wire it to topics. ROS is an optional dependency: rospy and rclpy come from a ROS installation
(Debian: `apt-get install python3-rospy python3-geometry-msgs python3-sensor-msgs`), never from pip.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import numpy as np

from vinetrain.control.pipeline import FramePipeline
from vinetrain.control.settings import SPCSettings
from vinetrain.core.config import at_least, setting
from vinetrain.core.errors import VinetrainError
from vinetrain.frames.messages import MM, decode_colour, decode_depth, stamp_ns

SOURCE = "ros-node settings"


@dataclass(frozen=True)
class NodeSettings(SPCSettings):
    """Topics, rates and, from SPCSettings, the controller's parameters (the same as `control`'s)."""

    rgb_topic: str = setting("/camera/color/image_raw", "Colour topic (sensor_msgs/Image or CompressedImage).")
    depth_topic: str = setting("/camera/aligned_depth_to_color/image_raw", "Depth aligned to colour (16UC1 mm or "
                               "32FC1 m); an empty name runs without the depth cut.")
    cmd_topic: str = setting("/cmd_vel", "Where geometry_msgs/Twist commands go.")
    mask_topic: str = setting("", "Publish the thresholded mask here as a mono8 image (empty: do not).")
    rate: float = setting(5.0, "Command rate in Hz (the paper's controller: 5 Hz).")
    watchdog: float = setting(1.0, "Seconds without a new colour frame before the robot is stopped.")
    on_fault: str = setting("stop", "On a frame without a corridor: stop (zero velocity) or hold.")

    def __post_init__(self) -> None:
        super().__post_init__()
        at_least(SOURCE, "rate", self.rate, 0.1)
        at_least(SOURCE, "watchdog", self.watchdog, 0.0)
        if self.on_fault not in ("stop", "hold"):
            raise VinetrainError(f"{SOURCE}: on_fault = {self.on_fault!r} is not one of stop, hold")


@dataclass(frozen=True)
class Output:
    v_x: float
    w_z: float
    reason: str  # "command", "fault", "watchdog" or "waiting"
    mask: np.ndarray | None = None


class NodeCore:
    """Frames in (from callbacks), one command per `tick` (from the timer)."""

    def __init__(self, pipeline: FramePipeline, settings: NodeSettings,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.pipeline, self.settings, self.clock = pipeline, settings, clock
        self.rgb: tuple[float, np.ndarray] | None = None  # (stamp, frame), the newest not yet used
        self.depths: list[tuple[float, np.ndarray]] = []  # recent depth frames, to pair by stamp
        self.last_frame_at: float | None = None
        self.last = Output(0.0, 0.0, "waiting")

    def on_rgb(self, stamp: float, rgb: np.ndarray) -> None:
        self.rgb = (stamp, rgb)
        self.last_frame_at = self.clock()

    def on_depth(self, stamp: float, depth: np.ndarray) -> None:
        self.depths = [*self.depths[-9:], (stamp, depth)]

    def _depth_for(self, stamp: float) -> np.ndarray | None:
        if not self.settings.depth_topic or not self.depths:
            return None
        return min(self.depths, key=lambda item: abs(item[0] - stamp))[1]

    def tick(self) -> Output:
        if self.last_frame_at is None:
            return Output(0.0, 0.0, "waiting")
        if self.clock() - self.last_frame_at > self.settings.watchdog:
            self.pipeline.reset()  # the next frame starts from rest, as after a fault
            return Output(0.0, 0.0, "watchdog")
        if self.rgb is None:  # no new frame since the last tick (camera slower than the timer): same command
            return self.last
        stamp, rgb = self.rgb
        self.rgb = None
        command, mask = self.pipeline.step(rgb, self._depth_for(stamp))
        self.last = Output(command.v_x, command.w_z, "fault" if command.fault else "command", mask)
        return self.last


def _callbacks(core: NodeCore, settings: NodeSettings) -> tuple[Callable[[Any], None], Callable[[Any], None]]:
    """The colour and the depth topic's callbacks: rospy's and rclpy's messages decode as a bag's do."""

    def on_colour(msg: Any) -> None:
        core.on_rgb(stamp_ns(msg) * 1e-9, decode_colour(msg, settings.rgb_topic))

    def on_depth(msg: Any) -> None:
        core.on_depth(stamp_ns(msg) * 1e-9, decode_depth(msg, MM, settings.depth_topic))

    return on_colour, on_depth


def _mask_message(image_class: Any, mask: np.ndarray) -> Any:
    message = image_class()
    message.height, message.width = mask.shape
    message.encoding, message.is_bigendian, message.step = "mono8", 0, mask.shape[1]
    message.data = (mask.astype(np.uint8) * 255).tobytes()
    return message


def run_ros1(core: NodeCore, settings: NodeSettings, rospy: Any = None, msgs: Any = None) -> None:
    """Spin a rospy node until shutdown; `rospy`/`msgs` (a namespace with Twist, Image, CompressedImage) for tests."""
    if rospy is None:
        try:
            import rospy
            from geometry_msgs.msg import Twist
            from sensor_msgs.msg import CompressedImage, Image
        except ImportError as exc:
            raise VinetrainError("ROS 1 is not installed here: install rospy and the message packages (Debian: "
                                 "apt-get install python3-rospy python3-geometry-msgs python3-sensor-msgs), or use "
                                 "--ros 2 with rclpy") from exc
        msgs = SimpleNamespace(Twist=Twist, Image=Image, CompressedImage=CompressedImage)
    rospy.init_node("vinetrain_spc", anonymous=False, disable_signals=False)
    publisher = rospy.Publisher(settings.cmd_topic, msgs.Twist, queue_size=1)
    mask_publisher = rospy.Publisher(settings.mask_topic, msgs.Image, queue_size=1) if settings.mask_topic else None
    compressed = settings.rgb_topic.endswith("/compressed")
    on_colour, on_depth = _callbacks(core, settings)
    rospy.Subscriber(settings.rgb_topic, msgs.CompressedImage if compressed else msgs.Image, on_colour,
                     queue_size=1, buff_size=2**24)
    if settings.depth_topic:
        rospy.Subscriber(settings.depth_topic, msgs.Image, on_depth, queue_size=2, buff_size=2**24)

    def publish(_event: Any = None) -> None:
        output = core.tick()
        twist = msgs.Twist()
        twist.linear.x, twist.angular.z = output.v_x, output.w_z
        publisher.publish(twist)
        if mask_publisher is not None and output.mask is not None:
            mask_publisher.publish(_mask_message(msgs.Image, output.mask))

    rospy.Timer(rospy.Duration(1.0 / settings.rate), publish)
    rospy.spin()


def run_ros2(core: NodeCore, settings: NodeSettings) -> None:
    try:
        import rclpy
        from geometry_msgs.msg import Twist
        from sensor_msgs.msg import CompressedImage, Image
    except ImportError as exc:
        raise VinetrainError("ROS 2 is not installed here (rclpy): source your ROS 2 setup, or use --ros 1") from exc
    rclpy.init()
    node = rclpy.create_node("vinetrain_spc")
    publisher = node.create_publisher(Twist, settings.cmd_topic, 1)
    mask_publisher = node.create_publisher(Image, settings.mask_topic, 1) if settings.mask_topic else None
    compressed = settings.rgb_topic.endswith("/compressed")
    on_colour, on_depth = _callbacks(core, settings)
    node.create_subscription(CompressedImage if compressed else Image, settings.rgb_topic, on_colour, 1)
    if settings.depth_topic:
        node.create_subscription(Image, settings.depth_topic, on_depth, 2)

    def publish() -> None:
        output = core.tick()
        twist = Twist()
        twist.linear.x, twist.angular.z = float(output.v_x), float(output.w_z)
        publisher.publish(twist)
        if mask_publisher is not None and output.mask is not None:
            message = _mask_message(Image, output.mask)
            message.header.stamp = node.get_clock().now().to_msg()
            mask_publisher.publish(message)

    node.create_timer(1.0 / settings.rate, publish)
    try:
        rclpy.spin(node)
    finally:
        node.destroy_node()
        rclpy.shutdown()
