"""`vinetrain ros-node`: the SPC controller on live RGB-D topics, Twist commands out."""

from __future__ import annotations

from pathlib import Path

import typer

from vinetrain.cli import common
from vinetrain.core.config import SettingsInput
from vinetrain.core.run import RunOptions
from vinetrain.ros_node import NodeSettings


def register(app: typer.Typer) -> None:
    # ROS's own arguments follow ours: ROS 2's after --ros-args, ROS 1's remaps and private parameters (a:=b).
    common.command(app, "ros-node", ros_node_command,
                   context_settings={"allow_extra_args": True, "ignore_unknown_options": True})


@common.settings_options(NodeSettings, panel="Node settings")
def ros_node_command(
    ctx: typer.Context,
    model: Path = common.model_option("that segments the colour frames", required=True),
    ros: str = typer.Option("auto", help="ROS version: 1 (rospy), 2 (rclpy) or auto (whichever imports)."),
    device: str = common.device_option(),
    settings: SettingsInput = common.SETTINGS,
) -> None:
    """Subscribe to the colour and aligned depth topics, publish geometry_msgs/Twist at --rate Hz from the same
    pipeline as `vinetrain control`; zero velocity on a fault, when the camera stops (--watchdog) and when the node
    is stopped (Ctrl-C, SIGTERM).

    The node settings are ROS parameters too, which override the options: ROS 2 `--ros-args -p v_max:=0.5` or
    `--ros-args --params-file params.yaml` (`vinetrain_spc: {ros__parameters: {v_max: 0.5}}`), ROS 1
    `_v_max:=0.5` or a launch file's private parameters. Remaps: ROS 2 `--ros-args -r old:=new`, ROS 1
    `old:=new`."""
    from vinetrain.ros_node import run_node

    run_node(model, settings.build(), RunOptions(device), ros=ros, ros_args=ctx.args)
