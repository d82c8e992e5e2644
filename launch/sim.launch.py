"""The simulated arm and its controller: `ros2 launch imcic_ros sim.launch.py [profile:=realistic]
[bag:=runs/1/bag]`.

Starts sim_node (imcic_sim) and controller_node (imcic_controller), both with the same profile
file from the package's share folder: config/paper.yaml (the paper's ideal sensors),
config/realistic.yaml (a real arm's sensors and delay) or config/driver.yaml (the simulator as
a stand-in for a ros2_control driver). With `bag`, recorder_node (imcic_recorder) records the run
into that folder, which must not exist yet. The launch ends when the simulator does (after the
profile's `duration`); the controller then stops safely and the recorder closes the bag.

Each node waits for its readers, as `imcic run` starts them: the simulator for the controller
(and the recorder), the controller for the simulator's reader of its commands (and the
recorder's of its commands, reference and impedance error), so that no step is missed.
"""

from __future__ import annotations

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction, RegisterEventHandler, Shutdown
from launch.event_handlers import OnProcessExit
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

SHARE = get_package_share_directory("imcic_ros")


def _nodes(context) -> list:
    profile_file = os.path.join(SHARE, "config", LaunchConfiguration("profile").perform(context) + ".yaml")
    bag = LaunchConfiguration("bag").perform(context)
    sim = Node(
        package="imcic_ros",
        executable="sim_node",
        name="imcic_sim",
        parameters=[profile_file, {"wait_for_subscribers": 2 if bag else 1}],
        output="screen",
    )
    controller = Node(
        package="imcic_ros",
        executable="controller_node",
        name="imcic_controller",
        parameters=[profile_file, {"wait_for_subscribers": 4 if bag else 1}],
        output="screen",
    )
    nodes = [sim, controller, RegisterEventHandler(OnProcessExit(target_action=sim, on_exit=[Shutdown()]))]
    if bag:
        nodes.append(
            Node(
                package="imcic_ros",
                executable="recorder_node",
                name="imcic_recorder",
                parameters=[{"output": bag}],
                output="screen",
            )
        )
    return nodes


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription(
        [
            DeclareLaunchArgument(
                "profile",
                default_value="paper",
                choices=["paper", "realistic", "driver"],
                description="the parameter file of both nodes: config/PROFILE.yaml of the package's share",
            ),
            DeclareLaunchArgument(
                "bag",
                default_value="",
                description="a folder to record the run into with recorder_node (must not exist); empty: no recording",
            ),
            OpaqueFunction(function=_nodes),
        ]
    )
