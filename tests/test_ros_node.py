"""`vinetrain ros-node`: the node's logic and its rospy wiring, against `vinetrain control` on the same frames.

The wiring is driven through a stand-in for rospy (ROS itself is an optional system install), which records the
subscriptions, the timer and every Twist published, and plays the frames while the node waits for a signal. The
real ROS 1 and ROS 2 nodes: tests/test_ros_integration.py and tests/test_ros2_integration.py.
"""

from __future__ import annotations

import array
from types import SimpleNamespace

import cv2
import numpy as np
import pytest
from test_control import GreenPredictor

from vinetrain.control.run import sequence
from vinetrain.control.run.pipeline import FramePipeline
from vinetrain.control.settings import ControlSettings
from vinetrain.core.errors import VinetrainError
from vinetrain.core.io import read_rgb
from vinetrain.frames.messages import MM, decode_colour, decode_depth, stamp_ns
from vinetrain.ros_node import NodeCore, NodeSettings, run_ros1, with_parameters
from vinetrain.synth import SynthConfig, synth


class FakeRospy:
    """rospy as the node uses it; `while_running` is called once the node is up, in place of its wait for a
    signal, with the private parameters set by `params`."""

    def __init__(self, while_running=lambda: None, params=None):
        self.subscribers, self.published, self.timers = {}, {}, []
        self.while_running, self.params, self.argv = while_running, params or {}, None

    def init_node(self, name, argv, **kwargs):
        self.argv = argv

    def get_name(self):
        return "/vinetrain_spc"

    def get_param_names(self):
        return ["/rosdistro", *(f"/vinetrain_spc/{name}" for name in self.params)]

    def get_param(self, name):
        return self.params[name.removeprefix("/vinetrain_spc/")]

    def delete_param(self, name):
        del self.params[name.removeprefix("/vinetrain_spc/")]

    def Publisher(self, topic, cls, queue_size):  # noqa: N802 (rospy's names)
        sent = self.published.setdefault(topic, [])
        return SimpleNamespace(publish=sent.append)

    def Subscriber(self, topic, cls, callback, **kwargs):  # noqa: N802
        self.subscribers[topic] = callback

    def Duration(self, seconds):  # noqa: N802
        return seconds

    def Timer(self, period, callback):  # noqa: N802
        self.timers.append((period, callback))
        return SimpleNamespace(shutdown=lambda: None, join=lambda: None)

    def is_shutdown(self):
        self.while_running()
        return True

    def signal_shutdown(self, reason):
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
    monkeypatch.setattr(sequence, "load_model", lambda *_: GreenPredictor())
    rows = sequence.control(tmp_path / "c.csv", model="green", rgb=folder / "rgb", depth=folder / "depth",
                            settings=ControlSettings(v_max=0.6)).rows
    assert sum(int(r["fault"]) for r in rows) <= 1

    clock = Clock()

    def play():  # the camera streams, then stops
        (period, publish), = rospy.timers
        assert period == pytest.approx(0.2)  # 5 Hz
        for index, frame in enumerate(frames):
            clock.now = 0.2 * index
            depth_mm = cv2.imread(str(site / "depth" / f"{frame.stem}.png"), cv2.IMREAD_UNCHANGED)
            rospy.subscribers[settings.depth_topic](image_message(depth_mm, "16UC1", clock.now))
            rgb = read_rgb(frame)
            bgr = np.ascontiguousarray(rgb[:, :, ::-1])
            rospy.subscribers[settings.rgb_topic](image_message(bgr, "bgr8", clock.now))
            publish(None)
        clock.now += 1.5
        publish(None)

    def make_core(final):
        return NodeCore(FramePipeline(GreenPredictor(), final.spc()), final, clock=clock)

    rospy, settings = FakeRospy(play, params={"v_max": 0.6}), NodeSettings(watchdog=1.0, v_max=0.3)
    run_ros1(settings, make_core, ["_v_max:=0.6"], rospy=rospy, msgs=MSGS)
    assert rospy.argv == ["vinetrain_spc", "_v_max:=0.6"]  # rospy reads remaps and private parameters from it
    *commands, watchdog, stopped = rospy.published["/cmd_vel"]
    # The private parameter v_max = 0.6 over the option's 0.3.
    assert [t.linear.x for t in commands] == pytest.approx([float(r["v_x"]) for r in rows], abs=1e-5)
    assert [t.angular.z for t in commands] == pytest.approx([float(r["w_z"]) for r in rows], abs=1e-5)
    assert max(t.angular.z for t in commands) > 0.02  # a left drive turns left
    # The camera stopped: after the watchdog the robot gets zero velocity; and once more when the node ends.
    assert (watchdog.linear.x, watchdog.angular.z) == (stopped.linear.x, stopped.angular.z) == (0.0, 0.0)


def test_ros_parameters_override_the_options_through_the_same_checks():
    settings = NodeSettings(v_max=0.3, rate=10.0)
    updated = with_parameters(settings, {"v_max": 0.5, "rate": 4, "on_fault": "hold"}, "ROS parameters")
    assert (updated.v_max, updated.rate, updated.on_fault) == (0.5, 4.0, "hold")
    assert updated.watchdog == settings.watchdog
    with pytest.raises(VinetrainError, match="rate = 0.0 is out of range"):
        with_parameters(settings, {"rate": 0.0}, "ROS parameters")
    with pytest.raises(VinetrainError, match="ROS parameters: v_max: expected a number, got 'fast'"):
        with_parameters(settings, {"v_max": "fast"}, "ROS parameters")
    with pytest.raises(VinetrainError, match="ROS parameters: unknown key.* vmax"):
        with_parameters(settings, {"vmax": 0.5}, "ROS parameters")


def test_an_unknown_private_parameter_is_refused():
    with pytest.raises(VinetrainError, match="ROS parameters of /vinetrain_spc: unknown key.* vmax"):
        run_ros1(NodeSettings(), lambda final: None, rospy=FakeRospy(params={"vmax": 0.5}), msgs=MSGS)


def test_a_refused_private_parameter_does_not_stay_on_the_master():
    """Issue 32, item 9: ROS 1 keeps private parameters on the master after the node exits. A bad one given now
    is deleted again, so the corrected command starts; one from before is named with how to remove it."""
    rospy = FakeRospy(params={"rate": 0.0})
    with pytest.raises(VinetrainError, match=r"rate = 0.0 is out of range .*this command line; the master keeps "
                                             r"none of them"):
        run_ros1(NodeSettings(), lambda final: None, ["_rate:=0"], rospy=rospy, msgs=MSGS)
    assert rospy.params == {}
    rospy = FakeRospy(params={"rate": 0.0, "vmax": 0.5})
    with pytest.raises(VinetrainError, match=r"unknown key.* vmax.* holds /vinetrain_spc/vmax from an earlier "
                                             r"start.*`rosparam delete /vinetrain_spc/NAME`"):
        run_ros1(NodeSettings(), lambda final: None, ["_rate:=0"], rospy=rospy, msgs=MSGS)
    assert rospy.params == {"vmax": 0.5}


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
