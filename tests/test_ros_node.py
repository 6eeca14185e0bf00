"""`vinetrain ros-node`: the node's logic and its rospy wiring, against `vinetrain control` on the same frames.

The wiring is driven through a stand-in for rospy (ROS itself is an optional system install), which records the
subscriptions, the timer and every Twist published.
"""

from __future__ import annotations

import array
from types import SimpleNamespace

import cv2
import numpy as np
import pytest
from test_control import GreenPredictor

from vinetrain.control import sequence
from vinetrain.control.pipeline import FramePipeline
from vinetrain.core.errors import VinetrainError
from vinetrain.core.io import read_rgb
from vinetrain.frames.messages import MM, decode_colour, decode_depth, stamp_ns
from vinetrain.ros_node import NodeCore, NodeSettings, run_ros1
from vinetrain.synth import SynthConfig, synth


class FakeRospy:
    def __init__(self):
        self.subscribers, self.published, self.timers = {}, {}, []

    def init_node(self, *args, **kwargs):
        pass

    def Publisher(self, topic, cls, queue_size):  # noqa: N802 (rospy's names)
        sent = self.published.setdefault(topic, [])
        return SimpleNamespace(publish=sent.append)

    def Subscriber(self, topic, cls, callback, **kwargs):  # noqa: N802
        self.subscribers[topic] = callback

    def Duration(self, seconds):  # noqa: N802
        return seconds

    def Timer(self, period, callback):  # noqa: N802
        self.timers.append((period, callback))

    def spin(self):
        pass


def twist():
    return SimpleNamespace(linear=SimpleNamespace(x=0.0), angular=SimpleNamespace(z=0.0))


MSGS = SimpleNamespace(Twist=twist, Image=lambda: SimpleNamespace(), CompressedImage=lambda: SimpleNamespace())


def image_message(array: np.ndarray, encoding: str, stamp: float):
    height, width = array.shape[:2]
    return SimpleNamespace(header=SimpleNamespace(stamp=SimpleNamespace(secs=int(stamp), nsecs=int(stamp % 1 * 1e9))),
                           height=height, width=width, encoding=encoding, is_bigendian=0,
                           step=array.strides[0], data=array.tobytes())


@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    out = tmp_path_factory.mktemp("synth") / "s"
    synth(out, SynthConfig(sites=["baone"], frames=4, width=320, height=240, seed=2))
    site = out / "baone"
    # One drive (the left orientation) as the camera would stream it.
    return site, sorted((site / "images").glob("baone_left_*.jpg"))


class Clock:
    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


def test_twists_match_vinetrain_control_and_the_watchdog_stops_the_robot(drive, monkeypatch, tmp_path):
    site, frames = drive
    folder = tmp_path / "frames"
    (folder / "rgb").mkdir(parents=True)
    (folder / "depth").mkdir()
    for frame in frames:
        (folder / "rgb" / frame.name).symlink_to(frame)
        (folder / "depth" / f"{frame.stem}.png").symlink_to(site / "depth" / f"{frame.stem}.png")
    monkeypatch.setattr(sequence, "load_model", lambda model, device: GreenPredictor())
    rows = sequence.control(tmp_path / "c.csv", model="green", rgb=folder / "rgb", depth=folder / "depth")
    assert sum(int(r["fault"]) for r in rows) <= 1

    rospy, clock, settings = FakeRospy(), Clock(), NodeSettings(watchdog=1.0)
    core = NodeCore(FramePipeline(GreenPredictor()), settings, clock=clock)
    run_ros1(core, settings, rospy=rospy, msgs=MSGS)
    (period, publish), = rospy.timers
    assert period == pytest.approx(0.2)  # 5 Hz
    for index, frame in enumerate(frames):
        clock.now = 0.2 * index
        depth_mm = cv2.imread(str(site / "depth" / f"{frame.stem}.png"), cv2.IMREAD_UNCHANGED)
        rospy.subscribers[settings.depth_topic](image_message(depth_mm, "16UC1", clock.now))
        rgb = read_rgb(frame)
        rospy.subscribers[settings.rgb_topic](image_message(np.ascontiguousarray(rgb[:, :, ::-1]), "bgr8", clock.now))
        publish(None)
    sent = rospy.published["/cmd_vel"]
    assert [t.linear.x for t in sent] == pytest.approx([float(r["v_x"]) for r in rows], abs=1e-5)
    assert [t.angular.z for t in sent] == pytest.approx([float(r["w_z"]) for r in rows], abs=1e-5)
    assert max(t.angular.z for t in sent) > 0.02  # a left drive turns left
    # The camera stops: after the watchdog the robot gets zero velocity.
    clock.now += 1.5
    publish(None)
    assert (sent[-1].linear.x, sent[-1].angular.z) == (0.0, 0.0)


def test_no_frame_yet_and_a_fault_give_zero_velocity():
    clock = Clock()
    core = NodeCore(FramePipeline(GreenPredictor()), NodeSettings(depth_topic=""), clock=clock)
    assert core.tick().reason == "waiting" and core.tick().v_x == 0.0
    green = np.zeros((224, 224, 3), np.uint8)
    green[:] = (40, 160, 40)  # canopy everywhere: no corridor
    core.on_rgb(0.0, green)
    output = core.tick()
    assert output.reason == "fault" and (output.v_x, output.w_z) == (0.0, 0.0)


def test_live_and_recorded_messages_decode_alike():
    """rospy's bytes, rclpy's array.array and rosbags' numpy data; ROS 1 (secs, nsecs) and ROS 2 stamps."""
    rgb = np.arange(4 * 6 * 3, dtype=np.uint8).reshape(4, 6, 3)
    rospy_msg = image_message(np.ascontiguousarray(rgb[:, :, ::-1]), "bgr8", 12.5)
    ros2_stamp = SimpleNamespace(stamp=SimpleNamespace(sec=12, nanosec=500_000_000))
    rclpy_msg = SimpleNamespace(**{**vars(rospy_msg), "header": ros2_stamp, "data": array.array("B", rospy_msg.data)})
    rosbags_msg = SimpleNamespace(**{**vars(rospy_msg), "data": np.frombuffer(rospy_msg.data, np.uint8)})
    for msg in (rospy_msg, rclpy_msg, rosbags_msg):
        np.testing.assert_array_equal(decode_colour(msg, "/rgb"), rgb)
        assert stamp_ns(msg) == 12_500_000_000
    mm = np.array([[0, 1500], [2000, 65535]], np.uint16)
    np.testing.assert_allclose(decode_depth(image_message(mm, "16UC1", 0.0), MM, "/d"), mm / 1000, rtol=1e-6)
    metres = np.array([[np.nan, 1.5], [np.inf, -1.0]], np.float32)
    assert decode_depth(image_message(metres, "32FC1", 0.0), MM, "/d").tolist() == [[0.0, 1.5], [0.0, 0.0]]
    short = SimpleNamespace(**{**vars(rospy_msg), "data": rospy_msg.data[:10]})
    with pytest.raises(VinetrainError, match="/rgb: 10 bytes do not hold a 6x4 bgr8 image of step 18"):
        decode_colour(short, "/rgb")


def test_settings_are_checked():
    with pytest.raises(VinetrainError, match="rate = 0.0 is out of range"):
        NodeSettings(rate=0.0)
    with pytest.raises(VinetrainError, match="on_fault = 'drive on'"):
        NodeSettings(on_fault="drive on")


def test_a_blind_frame_follows_the_fault_policy():
    rows = np.full((224, 224, 3), 128, np.uint8)
    rows[:, :60] = rows[:, 160:] = (40, 160, 40)  # canopy on both sides, the corridor [60, 160) between
    white = np.full((224, 224, 3), 255, np.uint8)  # over-exposed: nothing seen
    for policy in ("stop", "hold"):
        core = NodeCore(FramePipeline(GreenPredictor(), on_fault=policy), NodeSettings(depth_topic=""),
                        clock=lambda: 0.0)
        sent = []
        for frame in (rows, white, white, white, white):
            core.on_rgb(0.0, frame)
            sent.append(core.tick())
        # The fusion window (S = 3) holds the corridor for two white frames; then the robot sees nothing.
        assert [o.reason for o in sent] == ["command"] * 3 + ["fault"] * 2 and sent[0].v_x > 0
        expected = (0.0, 0.0) if policy == "stop" else (sent[2].v_x, sent[2].w_z)
        assert [(o.v_x, o.w_z) for o in sent[3:]] == [expected] * 2
