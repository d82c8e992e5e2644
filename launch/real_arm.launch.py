"""imcic_controller beside a ros2_control arm: `ros2 launch imcic_ros real_arm.launch.py`.

Starts, from the package's share folder:
- ros2_control_node with config/ros2_control.yaml; it reads the URDF (urdf/imcic_arm.urdf, whose
  <ros2_control> block names the hardware plugin) from /robot_description;
- robot_state_publisher, which publishes that URDF and the arm's TF from /joint_states;
- the spawners of joint_state_broadcaster and force_torque_sensor_broadcaster, then, once both
  are active, of effort_controller;
- once effort_controller is active, imcic_controller on the wall clock, pairing each state with
  the newest wrench, reading the driver's effort as measured, the force in the tool frame, and
  /force_torque_sensor_broadcaster/wrench as its ft_sensor/wrench.

A spawner that fails stops the launch: imcic_controller never starts without its command path.
Arguments (`ros2 launch imcic_ros real_arm.launch.py --show-args`): the reference source,
autostart, a parameter file for the controller's gains, its realtime settings, and the URDF and
controllers file of another arm. docs/real-arm.md walks through it.
"""

from __future__ import annotations

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, LogInfo, OpaqueFunction, RegisterEventHandler, Shutdown
from launch.event_handlers import OnProcessExit
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue

SHARE = get_package_share_directory("imcic_ros")
CONTROLLER_MANAGER = "/controller_manager"


def _after(spawner: Node, then: list, what: str) -> RegisterEventHandler:
    """`then` once `spawner` has exited 0; a failed spawner ends the launch instead."""

    def on_exit(event, _context):
        if event.returncode == 0:
            return then
        return [
            LogInfo(msg=f"spawning {what} failed (exit {event.returncode}): imcic_controller is not started"),
            Shutdown(reason=f"the spawner of {what} failed"),
        ]

    return RegisterEventHandler(OnProcessExit(target_action=spawner, on_exit=on_exit))


def _nodes(context) -> list:
    urdf = LaunchConfiguration("urdf").perform(context)
    controllers = LaunchConfiguration("controllers").perform(context)
    params_file = LaunchConfiguration("params_file").perform(context)
    with open(urdf, encoding="utf-8") as f:
        description = ParameterValue(f.read(), value_type=str)

    control_node = Node(
        package="controller_manager",
        executable="ros2_control_node",
        parameters=[controllers],
        # Jazzy's controller manager takes the URDF from robot_state_publisher's topic.
        remappings=[("~/robot_description", "/robot_description")],
        output="both",
    )
    state_publisher = Node(
        package="robot_state_publisher",
        executable="robot_state_publisher",
        parameters=[{"robot_description": description}],
        output="both",
    )
    broadcasters = Node(
        package="controller_manager",
        executable="spawner",
        arguments=[
            "joint_state_broadcaster",
            "force_torque_sensor_broadcaster",
            "--controller-manager",
            CONTROLLER_MANAGER,
            "--param-file",
            controllers,
        ],
        output="both",
    )
    effort = Node(
        package="controller_manager",
        executable="spawner",
        arguments=["effort_controller", "--controller-manager", CONTROLLER_MANAGER, "--param-file", controllers],
        output="both",
    )
    controller = Node(
        package="imcic_ros",
        executable="controller_node",
        name="imcic_controller",
        parameters=[
            *([params_file] if params_file else []),
            {
                # The driver's clock: no /clock beside a ros2_control arm.
                "use_sim_time": False,
                # The broadcasters publish states and wrenches on their own: no equal stamps.
                "wrench.pairing": "latest",
                # force_torque_sensor_broadcaster publishes in tool_link, x along link 2.
                "wrench.frame": "tool",
                # A driver's effort is a reading, never the torque the law commanded.
                "effort_feedback": "measured",
                "reference.source": LaunchConfiguration("reference_source"),
                "autostart": ParameterValue(LaunchConfiguration("autostart"), value_type=bool),
                "thread_priority": ParameterValue(LaunchConfiguration("thread_priority"), value_type=int),
                "cpu_dma_latency": ParameterValue(LaunchConfiguration("cpu_dma_latency"), value_type=int),
            },
        ],
        remappings=[("ft_sensor/wrench", "/force_torque_sensor_broadcaster/wrench")],
        output="screen",
    )
    return [
        control_node,
        state_publisher,
        broadcasters,
        _after(broadcasters, [effort], "the broadcasters"),
        _after(effort, [controller], "effort_controller"),
    ]


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription(
        [
            DeclareLaunchArgument(
                "reference_source",
                default_value="task",
                choices=["task", "hold", "target"],
                description="imcic_controller's reference.source: the scripted task, the pose at activation, "
                "or ~/target",
            ),
            DeclareLaunchArgument(
                "autostart",
                default_value="true",
                choices=["true", "false"],
                description="configure and activate imcic_controller at start; false: it waits for "
                "`ros2 lifecycle set /imcic_controller configure` and `activate`",
            ),
            DeclareLaunchArgument(
                "params_file",
                default_value="",
                description="a parameter file for imcic_controller (law, gains, impedance, task, ft.*), "
                "read before this launch file's own settings; empty: the defaults",
            ),
            DeclareLaunchArgument(
                "thread_priority",
                default_value="-1",
                description="imcic_controller's SCHED_FIFO priority (-1: 50 on a real-time kernel, as the "
                "controller manager; 0: the normal scheduler; 1-99: that priority on any kernel)",
            ),
            DeclareLaunchArgument(
                "cpu_dma_latency",
                default_value="-1",
                description="imcic_controller's PM QoS request in us (-1: none; 0 on a dedicated machine)",
            ),
            DeclareLaunchArgument(
                "urdf",
                default_value=os.path.join(SHARE, "urdf", "imcic_arm.urdf"),
                description="the robot description, with its <ros2_control> block",
            ),
            DeclareLaunchArgument(
                "controllers",
                default_value=os.path.join(SHARE, "config", "ros2_control.yaml"),
                description="the controller manager's and the controllers' parameters",
            ),
            OpaqueFunction(function=_nodes),
        ]
    )
