"""`vinetrain ros-node`: the SPC controller on live RGB-D topics, Twist commands out."""

from __future__ import annotations

from pathlib import Path

import typer

from vinetrain.cli import common
from vinetrain.core.config import SettingsInput
from vinetrain.ros_node import NodeSettings


def register(app: typer.Typer) -> None:
    # ROS's own arguments follow ours: ROS 2's after --ros-args, ROS 1's remaps and private parameters (a:=b).
    common.command(app, "ros-node", ros_node_command,
                   context_settings={"allow_extra_args": True, "ignore_unknown_options": True})


@common.settings_options(NodeSettings, panel="Node settings")
def ros_node_command(
    ctx: typer.Context,
    model: Path = typer.Option(..., "--model", help="Checkpoint or ONNX file that segments the colour frames."),
    ros: str = typer.Option("auto", help="ROS version: 1 (rospy), 2 (rclpy) or auto (whichever imports)."),
    device: str = typer.Option("auto", help="auto, cpu, cuda or cuda:N."),
    settings: SettingsInput = common.SETTINGS,
) -> None:
    """Subscribe to the colour and aligned depth topics, publish geometry_msgs/Twist at --rate Hz from the same
    pipeline as `vinetrain control`; zero velocity on a fault, when the camera stops (--watchdog) and when the node
    is stopped (Ctrl-C, SIGTERM).

    The node settings are ROS parameters too, which override the options: ROS 2 `--ros-args -p v_max:=0.5` or
    `--ros-args --params-file params.yaml` (`vinetrain_spc: {ros__parameters: {v_max: 0.5}}`), ROS 1
    `_v_max:=0.5` or a launch file's private parameters. Remaps: ROS 2 `--ros-args -r old:=new`, ROS 1
    `old:=new`."""
    import importlib.util

    from vinetrain.control.pipeline import FramePipeline
    from vinetrain.core.errors import VinetrainError
    from vinetrain.ros_node import NodeCore, run_ros1, run_ros2
    from vinetrain.runtime.predictor import load_model

    node = settings.build()
    if ros not in ("auto", "1", "2"):
        raise VinetrainError(f"--ros {ros!r}: choose 1, 2 or auto")
    if ros == "auto":
        ros = "1" if importlib.util.find_spec("rospy") else "2" if importlib.util.find_spec("rclpy") else "1"
    ros_args = list(ctx.args)
    # Only ROS's arguments pass through, so that a mistyped option is still refused.
    if ros == "2" and ros_args and ros_args[0] != "--ros-args":
        raise VinetrainError(f"unexpected argument {ros_args[0]!r}: ROS 2 arguments follow --ros-args")
    if ros == "1" and (stray := [arg for arg in ros_args if ":=" not in arg]):
        raise VinetrainError(f"unexpected argument {stray[0]!r}: ROS 1 arguments are NAME:=VALUE")
    predictor = load_model(model, device, node.runtime, node.threads)

    def make_core(final: NodeSettings) -> NodeCore:
        # Loaded before ROS starts, so that a bad model fails at once; ROS parameters may still change its runtime.
        same = (final.runtime, final.threads) == (node.runtime, node.threads)
        used = predictor if same else load_model(model, device, final.runtime, final.threads)
        # on_fault is checked by NodeSettings, typed str until the choice is declared once (issue 33).
        pipeline = FramePipeline(used, final.spc(), on_fault=final.on_fault,  # type: ignore[arg-type]
                                 threshold=final.threshold)
        return NodeCore(pipeline, final)

    (run_ros1 if ros == "1" else run_ros2)(node, make_core, ros_args)
