"""A stand-in camera and robot for the ROS integration tests (tests/rosfixture.py runs it with a ROS client library,
rospy or rclpy, and numpy and OpenCV): starts the node (the command after `--`), plays frames on the colour and
aligned-depth topics, records the node's Twists and masks, then stops the frames (the watchdog), plays the first
frames again, signals the node and waits for it to end. Writes seen.json and masks.npy to --out.

Each frame is played once per 0.6 s so that the node (5 Hz) sees each exactly once; depth first, then colour, with
the same stamp.
"""

from __future__ import annotations

import argparse
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np

RGB_TOPIC = "/camera/color/image_raw"
DEPTH_TOPIC = "/camera/aligned_depth_to_color/image_raw"


class Ros1:
    def __init__(self) -> None:
        import rospy
        from geometry_msgs.msg import Twist
        from sensor_msgs.msg import CompressedImage, Image

        self.rospy, self.Twist, self.Image, self.CompressedImage = rospy, Twist, Image, CompressedImage
        rospy.init_node("rosdrive", anonymous=True, disable_signals=True)

    def publisher(self, topic, cls, best_effort):  # noqa: ANN001, ARG002 (ROS 1 has no QoS)
        return self.rospy.Publisher(topic, cls, queue_size=1)

    def subscribe(self, topic, cls, callback):  # noqa: ANN001
        self.rospy.Subscriber(topic, cls, callback, queue_size=10)

    def connected(self, publisher) -> bool:  # noqa: ANN001
        return publisher.get_num_connections() > 0

    def stamp(self):  # noqa: ANN201
        return self.rospy.Time.now()

    def spin(self, seconds: float) -> None:  # rospy calls back from threads of its own
        time.sleep(seconds)

    def close(self) -> None:
        self.rospy.signal_shutdown("done")


class Ros2:
    def __init__(self) -> None:
        import rclpy
        from geometry_msgs.msg import Twist
        from rclpy.qos import QoSProfile, qos_profile_sensor_data
        from sensor_msgs.msg import CompressedImage, Image

        self.rclpy, self.Twist, self.Image, self.CompressedImage = rclpy, Twist, Image, CompressedImage
        self.reliable, self.best_effort = QoSProfile(depth=1), qos_profile_sensor_data
        rclpy.init()
        self.node = rclpy.create_node("rosdrive")

    def publisher(self, topic, cls, best_effort):  # noqa: ANN001
        return self.node.create_publisher(cls, topic, self.best_effort if best_effort else self.reliable)

    def subscribe(self, topic, cls, callback):  # noqa: ANN001
        self.node.create_subscription(cls, topic, callback, 10)

    def connected(self, publisher) -> bool:  # noqa: ANN001
        return publisher.get_subscription_count() > 0

    def stamp(self):  # noqa: ANN201
        return self.node.get_clock().now().to_msg()

    def spin(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while (left := deadline - time.monotonic()) > 0:
            self.rclpy.spin_once(self.node, timeout_sec=left)

    def close(self) -> None:
        self.node.destroy_node()
        self.rclpy.shutdown()


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--ros", type=int, choices=(1, 2), required=True)
    parser.add_argument("--frames", type=Path, required=True)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--stop", choices=("SIGINT", "SIGTERM"), required=True)
    parser.add_argument("--colour", choices=("raw", "png"), default="raw")  # png: CompressedImage
    parser.add_argument("--depth", choices=("16UC1", "32FC1"), default="16UC1")
    parser.add_argument("--best-effort", action="store_true")  # as camera drivers publish
    parser.add_argument("--mask-topic", default="")
    parser.add_argument("--resume", type=int, default=0)  # after the watchdog, play frames 0 to this one again
    parser.add_argument("node", nargs="+")
    args = parser.parse_args()

    ros = Ros1() if args.ros == 1 else Ros2()
    meta = json.loads((args.frames / "meta.json").read_text())
    height, width = meta["height"], meta["width"]
    count = len(list(args.frames.glob("*.rgb")))
    compressed = args.colour == "png"
    colour = ros.publisher(RGB_TOPIC + "/compressed" if compressed else RGB_TOPIC,
                           ros.CompressedImage if compressed else ros.Image, args.best_effort)
    depth = ros.publisher(DEPTH_TOPIC, ros.Image, args.best_effort)
    twists: list[tuple[float, float, float]] = []  # (arrival, v_x, w_z)
    ros.subscribe("/cmd_vel", ros.Twist, lambda t: twists.append((time.monotonic(), t.linear.x, t.angular.z)))
    masks: list[np.ndarray] = []
    if args.mask_topic:
        ros.subscribe(args.mask_topic, ros.Image,
                      lambda m: masks.append(np.frombuffer(bytes(m.data), np.uint8).reshape(m.height, m.width)))

    args.out.mkdir(parents=True, exist_ok=True)
    log = (args.out / "node.log").open("w")
    node = subprocess.Popen(args.node, stdout=log, stderr=subprocess.STDOUT)
    deadline = time.monotonic() + 90
    while not (ros.connected(colour) and ros.connected(depth) and twists) and time.monotonic() < deadline:
        if node.poll() is not None:
            sys.exit(f"the node ended early:\n{(args.out / 'node.log').read_text()}")
        ros.spin(0.1)

    def image(data: bytes, encoding: str, step: int, stamp):  # noqa: ANN001, ANN202
        message = ros.Image()
        message.header.stamp = stamp
        message.height, message.width = height, width
        message.encoding, message.is_bigendian, message.step, message.data = encoding, 0, step, data
        return message

    def play(index: int) -> float:
        stamp = ros.stamp()
        millimetres = (args.frames / f"{index}.depth").read_bytes()
        if args.depth == "32FC1":
            metres = np.frombuffer(millimetres, "<u2").astype("<f4") / np.float32(1000)
            depth.publish(image(metres.tobytes(), "32FC1", 4 * width, stamp))
        else:
            depth.publish(image(millimetres, "16UC1", 2 * width, stamp))
        ros.spin(0.05)
        rgb = (args.frames / f"{index}.rgb").read_bytes()
        if compressed:
            bgr = cv2.cvtColor(np.frombuffer(rgb, np.uint8).reshape(height, width, 3), cv2.COLOR_RGB2BGR)
            message = ros.CompressedImage()
            message.header.stamp, message.format, message.data = stamp, "png", cv2.imencode(".png", bgr)[1].tobytes()
        else:
            message = image(rgb, "rgb8", 3 * width, stamp)
        colour.publish(message)
        return time.monotonic()

    after_frames, frame_masks = [], []
    for index in range(count):
        play(index)
        ros.spin(0.6)
        after_frames.append(twists[-1][1:])
        if args.mask_topic:
            frame_masks.append(masks[-1])
    ros.spin(1.8)
    after_watchdog = twists[-1][1:]
    for index in range(args.resume + 1):
        last_frame_at = play(index)
        ros.spin(0.6 if index < args.resume else 0.4)
    before_signal = twists[-1][1:]
    node.send_signal(getattr(signal, args.stop))
    deadline = time.monotonic() + 20
    while node.poll() is None and time.monotonic() < deadline:
        ros.spin(0.1)
    ros.spin(0.5)
    if node.poll() is None:
        node.kill()
    node.wait()
    ros.close()
    log.close()
    json.dump({"after_frames": after_frames, "after_watchdog": after_watchdog, "before_signal": before_signal,
               "final": twists[-1][1:], "final_after_s": twists[-1][0] - last_frame_at,
               "returncode": node.returncode, "output": (args.out / "node.log").read_text()},
              (args.out / "seen.json").open("w"))
    if frame_masks:
        np.save(args.out / "masks.npy", np.stack(frame_masks))


if __name__ == "__main__":
    main()
