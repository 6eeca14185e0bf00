"""`vinetrain ros-node` against a real ROS 1 master: frames played on the topics, Twists compared with
`vinetrain control` on the same frames, and the watchdog stopping the robot when the frames stop.

ROS 1 comes from Debian's packages (python3-rospy, the message packages, rosmaster), which the test installs as
root when they are missing, or skips with a message. Everything talks over loopback only.
"""

from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from dsfixture import make_dataset, train_small

from vinetrain.control.sequence import control
from vinetrain.core.io import read_mask, read_rgb, write_depth, write_rgb
from vinetrain.dataset.layout import read_manifest
from vinetrain.export.exporter import ExportSettings, export

pytestmark = pytest.mark.slow

SYSTEM_PYTHON = "/usr/bin/python3"  # Debian's ROS packages are built for it
DIST_PACKAGES = "/usr/lib/python3/dist-packages"
PACKAGES = ("python3-rospy", "python3-geometry-msgs", "python3-sensor-msgs", "python3-rosmaster")
FRAMES = 5

# Played with Debian's Python (rospy, no numpy there): depth then colour per frame, the same stamp, one frame per
# 0.6 s so that the node (5 Hz) sees each exactly once; the last Twist after each frame is recorded, then the
# frames stop and the Twist after the watchdog is recorded too.
DRIVER = r"""
import json, sys, time
import rospy
from geometry_msgs.msg import Twist
from sensor_msgs.msg import Image

folder, count = sys.argv[1], int(sys.argv[2])
meta = json.load(open(folder + "/meta.json"))
rospy.init_node("driver", anonymous=True)
received = []
rospy.Subscriber("/cmd_vel", Twist, lambda t: received.append((t.linear.x, t.angular.z)))
rgb = rospy.Publisher("/camera/color/image_raw", Image, queue_size=1)
depth = rospy.Publisher("/camera/aligned_depth_to_color/image_raw", Image, queue_size=1)
deadline = time.time() + 60
while (rgb.get_num_connections() == 0 or depth.get_num_connections() == 0 or not received) and time.time() < deadline:
    time.sleep(0.1)

def image(data, encoding, step, stamp):
    message = Image()
    message.header.stamp = stamp
    message.height, message.width = meta["height"], meta["width"]
    message.encoding, message.is_bigendian, message.step, message.data = encoding, 0, step, data
    return message

after_frames = []
for i in range(count):
    stamp = rospy.Time.now()
    depth.publish(image(open(f"{folder}/{i}.depth", "rb").read(), "16UC1", 2 * meta["width"], stamp))
    time.sleep(0.05)
    rgb.publish(image(open(f"{folder}/{i}.rgb", "rb").read(), "rgb8", 3 * meta["width"], stamp))
    time.sleep(0.6)
    after_frames.append(received[-1])
time.sleep(1.8)
json.dump({"after_frames": after_frames, "after_watchdog": received[-1]}, open(folder + "/twists.json", "w"))
"""


def _ros_available() -> bool:
    probe = [SYSTEM_PYTHON, "-c", "import rospy, geometry_msgs.msg, sensor_msgs.msg"]
    if not Path(SYSTEM_PYTHON).exists():
        return False
    if subprocess.run(probe, capture_output=True).returncode == 0 and shutil.which("rosmaster"):
        return True
    if shutil.which("apt-get") and os.geteuid() == 0:
        subprocess.run("apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "
                       f"--no-install-recommends {' '.join(PACKAGES)}", shell=True, capture_output=True, timeout=900)
    return subprocess.run(probe, capture_output=True).returncode == 0 and shutil.which("rosmaster") is not None


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    if not _ros_available():
        pytest.skip(f"ROS 1 is not installed and could not be installed (apt-get install {' '.join(PACKAGES)})")
    root = tmp_path_factory.mktemp("ros")
    ds = make_dataset(root / "ds")
    checkpoint = train_small(ds, root / "run")
    model = export(checkpoint, root / "model.onnx", settings=ExportSettings(frames=2)).path
    # The data set's own frames (green blobs the network learnt), with the blobs near and the rest far in depth,
    # so that the commands are not all faults.
    played = root / "played"
    samples = [s for s in read_manifest(ds) if s.split == "test"][:FRAMES]
    for i, sample in enumerate(samples):
        rgb = read_rgb(ds / sample.image)
        depth_mm = np.where(read_mask(ds / sample.mask), 1000, 4000).astype("<u2")
        write_rgb(played / "images" / f"{i:03d}.png", rgb)
        write_depth(played / "depth" / f"{i:03d}.png", depth_mm / 1000.0)
        (played / f"{i}.rgb").write_bytes(rgb.tobytes())
        (played / f"{i}.depth").write_bytes(depth_mm.tobytes())
    (played / "meta.json").write_text(json.dumps({"height": 64, "width": 64}))
    return model, played


def test_the_node_publishes_the_commands_of_vinetrain_control_and_stops_when_frames_stop(scene, tmp_path):
    model, played = scene
    expected = control(tmp_path / "c.csv", model=model, rgb=played / "images", depth=played / "depth", device="cpu")
    port = _free_port()
    env = {**os.environ, "ROS_MASTER_URI": f"http://127.0.0.1:{port}", "ROS_HOSTNAME": "127.0.0.1",
           "ROS_HOME": str(tmp_path / "ros_home"), "PYTHONPATH": ""}
    master = subprocess.Popen(["rosmaster", "--core", "-p", str(port)], env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)
    node_code = (f"import sys; sys.path.append({DIST_PACKAGES!r}); sys.argv = ['vinetrain', 'ros-node', '--model', "
                 f"{str(model)!r}, '--ros', '1', '--rate', '5', '--watchdog', '1.0', '--device', 'cpu']; "
                 "from vinetrain.cli import main; main()")
    node = subprocess.Popen([sys.executable, "-c", node_code], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        time.sleep(1.0)
        driver = subprocess.run([SYSTEM_PYTHON, "-c", DRIVER, str(played), str(FRAMES)], env=env,
                                capture_output=True, text=True, timeout=180)
        assert driver.returncode == 0, driver.stdout[-2000:] + driver.stderr[-2000:]
    finally:
        node.terminate()
        master.terminate()
        output = node.communicate(timeout=30)[0]
        master.wait(timeout=30)
    twists = json.loads((played / "twists.json").read_text())
    assert len(twists["after_frames"]) == FRAMES, output
    for (v_x, w_z), row in zip(twists["after_frames"], expected, strict=True):
        assert v_x == pytest.approx(float(row["v_x"]), abs=1e-5), output
        assert w_z == pytest.approx(float(row["w_z"]), abs=1e-5), output
    assert any(int(row["fault"]) == 0 and float(row["v_x"]) > 0 for row in expected)  # real commands, not only faults
    assert twists["after_watchdog"] == [0.0, 0.0]
