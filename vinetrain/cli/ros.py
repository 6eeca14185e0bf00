"""`vinetrain ros-node`: the SPC controller on live RGB-D topics, Twist commands out."""

from __future__ import annotations

from pathlib import Path

import typer

from vinetrain.cli import common
from vinetrain.core.config import SettingsInput
from vinetrain.ros_node import NodeSettings


def register(app: typer.Typer) -> None:
    common.command(app, "ros-node", ros_node_command)


@common.settings_options(NodeSettings, panel="Node settings")
def ros_node_command(
    model: Path = typer.Option(..., "--model", help="Checkpoint or ONNX file that segments the colour frames."),
    ros: str = typer.Option("auto", help="ROS version: 1 (rospy), 2 (rclpy) or auto (whichever imports)."),
    device: str = typer.Option("auto", help="auto, cpu, cuda or cuda:N."),
    settings: SettingsInput | None = None,
) -> None:
    """Subscribe to the colour and aligned depth topics, publish geometry_msgs/Twist at --rate Hz from the same
    pipeline as `vinetrain control`; zero velocity on a fault and when the camera stops (--watchdog)."""
    import importlib.util

    from vinetrain.control.pipeline import FramePipeline
    from vinetrain.core.errors import VinetrainError
    from vinetrain.ros_node import NodeCore, run_ros1, run_ros2
    from vinetrain.runtime.predictor import load_model

    settings = settings.build()
    if ros not in ("auto", "1", "2"):
        raise VinetrainError(f"--ros {ros!r}: choose 1, 2 or auto")
    if ros == "auto":
        ros = "1" if importlib.util.find_spec("rospy") else "2" if importlib.util.find_spec("rclpy") else "1"
    core = NodeCore(FramePipeline(load_model(model, device), settings.spc(), on_fault=settings.on_fault), settings)
    (run_ros1 if ros == "1" else run_ros2)(core, settings)
