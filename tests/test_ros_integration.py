"""`vinetrain ros-node --ros 1` as a user runs it, against a real ROS 1 master: vinetrain installed with pip into a
virtual environment over Debian's Python and its ROS packages, frames played on the topics by a stand-in camera
(tests/rosdrive.py), Twists compared with `vinetrain control` on the same frames, the watchdog stopping the robot
when the frames stop, a private parameter (`_v_max:=...`) taken, and Ctrl-C ending the node with a zero Twist.

ROS 1 comes from Debian's packages (python3-rospy, the message packages, rosmaster), which the test installs as
root when they are missing, or skips with a message. Everything talks over loopback only.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
from pathlib import Path

import pytest
from rosfixture import check_drive, drive, install_vinetrain, resume_frame, scene

from vinetrain.control.settings import ControlSettings

pytestmark = pytest.mark.slow

SYSTEM_PYTHON = "/usr/bin/python3"  # Debian's ROS packages are built for it
PACKAGES = ("python3-rospy", "python3-geometry-msgs", "python3-sensor-msgs", "python3-rosmaster", "python3-venv")
V_MAX = 0.5  # a private parameter of the node, to check that parameters are taken


def _ros_available() -> bool:
    probe = [SYSTEM_PYTHON, "-c", "import rospy, geometry_msgs.msg, sensor_msgs.msg, ensurepip"]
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
def venv(tmp_path_factory):
    """vinetrain installed as the README says, in a venv that sees Debian's rospy."""
    if not _ros_available():
        pytest.skip(f"ROS 1 is not installed and could not be installed (apt-get install {' '.join(PACKAGES)})")
    root = tmp_path_factory.mktemp("ros1")
    pip = install_vinetrain(root / "venv", SYSTEM_PYTHON, system_site_packages=True, cache=root / "pip-cache")
    assert pip.returncode == 0, pip.stdout[-3000:] + pip.stderr[-3000:]
    return root / "venv"


def test_the_node_publishes_the_commands_of_vinetrain_control_and_stops_when_frames_stop(venv, tmp_path_factory,
                                                                                         tmp_path):
    played = scene(tmp_path_factory)
    expected = played.expected(tmp_path / "c.csv", ControlSettings(v_max=V_MAX))
    port = _free_port()
    env = {**os.environ, "ROS_MASTER_URI": f"http://127.0.0.1:{port}", "ROS_HOSTNAME": "127.0.0.1",
           "ROS_HOME": str(tmp_path / "ros_home"), "PYTHONPATH": ""}
    master = subprocess.Popen(["rosmaster", "--core", "-p", str(port)], env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)
    node = [str(venv / "bin" / "vinetrain"), "ros-node", "--model", str(played.model), "--ros", "1", "--rate", "5",
            "--watchdog", "1.0", "--device", "cpu", f"_v_max:={V_MAX}"]
    try:
        seen = drive([str(venv / "bin" / "python")], played, tmp_path / "drive", node, ros=1, stop=signal.SIGINT,
                     resume=resume_frame(expected), env=env)
    finally:
        master.terminate()
        master.wait(timeout=30)
    check_drive(seen, expected, watchdog=1.0, approx=pytest.approx)
