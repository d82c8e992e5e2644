"""imcic_controller beside a ros2_control arm: `ros2 launch imcic_ros real_arm.launch.py`.

Starts, from the package's share folder:
- ros2_control_node with config/ros2_control.yaml; it reads the URDF (urdf/imcic_arm.urdf, whose
  <ros2_control> block names the hardware plugin) from /robot_description;
- robot_state_publisher, which publishes that URDF and the arm's TF from /joint_states;
- the spawners of joint_state_broadcaster and force_torque_sensor_broadcaster, then, once both
  are active, of effort_controller;
- once effort_controller is active, imcic_controller on the wall clock, pairing each state with
  the newest wrench, reading the driver's effort as measured, the force in the tool frame, and
  /force_torque_sensor_broadcaster/wrench as its ft_sensor/wrench; its reference holds the pose
  at activation unless an argument or the params_file says otherwise.

A spawner that fails stops the launch: imcic_controller never starts without its command path.
When imcic_controller exits, for any reason, the launch deactivates effort_controller, which
zeros the joints' efforts.

The arm is the `urdf` argument's: its <ros2_control> block names the joints that take an effort
(the chain's movable joints from `base_frame` to `tool_frame`) and the F/T sensor, and the
launch writes them into a copy of the `controllers` file (effort_controller's `joints`, the
broadcaster's `sensor_name` and `frame_id`), so that the URDF is the one place they are named.
A URDF other than the package's planar arm also goes to imcic_controller as its
`robot_description`, with the frames: the controller then takes its model, joints and limits
from it. A block that does not fit (a joint of the chain without an effort interface, no F/T
sensor, a tool frame that is not a link) stops the launch before anything starts, saying what
to change (imcic_ros.core.robot.hardware).
Arguments (`ros2 launch imcic_ros real_arm.launch.py --show-args`): the reference source,
autostart, a parameter file for the controller's gains, its realtime settings, and the URDF and
controllers file of another arm. docs/real-arm.md walks through it.
"""

from __future__ import annotations

import os
import tempfile

import yaml
from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import (
    DeclareLaunchArgument,
    ExecuteProcess,
    LogInfo,
    OpaqueFunction,
    RegisterEventHandler,
    Shutdown,
)
from launch.event_handlers import OnProcessExit
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue

from imcic_ros.core.robot.hardware import read_hardware, with_hardware
from imcic_ros.errors import ImcicError

SHARE = get_package_share_directory("imcic_ros")
#: The package's own arm, which imcic_controller knows in closed form (no robot_description).
PLANAR_URDF = os.path.join(SHARE, "urdf", "imcic_arm.urdf")
CONTROLLER_MANAGER = "/controller_manager"
EFFORT_CONTROLLER = "effort_controller"

#: The arguments that set a parameter of imcic_controller only when they are given: argument ->
#: (parameter, type of its value). Not given (the default ""), the params_file decides, or else
#: the launch's own setting below, or else the node's default.
GIVEN_ONLY: dict[str, tuple[str, type]] = {
    "reference_source": ("reference.source", str),
    "autostart": ("autostart", bool),
    "thread_priority": ("thread_priority", int),
    "cpu_dma_latency": ("cpu_dma_latency", int),
}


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


def _stop_on_exit(controller: Node) -> RegisterEventHandler:
    """Deactivate effort_controller once `controller` has exited, whatever ended it (a crash,
    SIGKILL, a normal exit): JointGroupEffortController zeros its joints' efforts on
    deactivation, where the last command would otherwise stay applied.

    `ros2 control switch_controllers --deactivate` (ros2controlcli) calls the controller
    manager's switch_controller service with BEST_EFFORT strictness and keeps the controller
    loaded: `ros2 control switch_controllers --activate effort_controller` brings it back before
    the next controller node starts. The controller_manager's `unspawner` would also unload it,
    so that only a new spawner could bring it back. Launch starts no process once it is itself
    shutting down (Ctrl-C): the controller's own zero command on SIGINT and the controller
    manager's stop cover that case."""
    deactivate = ExecuteProcess(
        cmd=[
            "ros2",
            "control",
            "switch_controllers",
            "--deactivate",
            EFFORT_CONTROLLER,
            "--controller-manager",
            CONTROLLER_MANAGER,
        ],
        output="both",
    )

    def on_exit(event, _context):
        return [
            LogInfo(
                msg=f"imcic_controller exited (code {event.returncode}): deactivating {EFFORT_CONTROLLER}, zero torque"
            ),
            deactivate,
        ]

    return RegisterEventHandler(OnProcessExit(target_action=controller, on_exit=on_exit))


def _arm_controllers(urdf: str, text: str, controllers_file: str, context) -> tuple[str, dict]:
    """The controllers file for the arm of `text` (a copy of `controllers_file` with the URDF's
    joints and F/T sensor, in a temporary file) and imcic_controller's arm parameters."""
    base = LaunchConfiguration("base_frame").perform(context)
    tool = LaunchConfiguration("tool_frame").perform(context)
    try:
        hardware = read_hardware(text, urdf, base, tool)
    except ImcicError as err:
        raise RuntimeError(f"real_arm.launch.py: {err}") from err
    with open(controllers_file, encoding="utf-8") as f:
        derived = with_hardware(yaml.safe_load(f) or {}, hardware, EFFORT_CONTROLLER)
    with tempfile.NamedTemporaryFile("w", prefix="imcic_controllers_", suffix=".yaml", delete=False) as out:
        yaml.safe_dump(derived, out, sort_keys=False)
    planar = os.path.exists(PLANAR_URDF) and os.path.samefile(urdf, PLANAR_URDF)
    arm = {
        "robot_description": ParameterValue(text, value_type=str),
        "base_frame": hardware.base_frame,
        "tool_frame": hardware.tool_frame,
    }
    return out.name, {} if planar else arm


def _nodes(context) -> list:
    urdf = LaunchConfiguration("urdf").perform(context)
    params_file = LaunchConfiguration("params_file").perform(context)
    with open(urdf, encoding="utf-8") as f:
        text = f.read()
    description = ParameterValue(text, value_type=str)
    controllers, arm = _arm_controllers(urdf, text, LaunchConfiguration("controllers").perform(context), context)
    given = {}
    for argument, (parameter, kind) in GIVEN_ONLY.items():
        value = LaunchConfiguration(argument)
        # A substitution, not the performed string: ParameterValue converts it to `kind` (a
        # plain "50" is refused for int).
        if value.perform(context):
            given[parameter] = ParameterValue(value, value_type=kind)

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
        arguments=[EFFORT_CONTROLLER, "--controller-manager", CONTROLLER_MANAGER, "--param-file", controllers],
        output="both",
    )
    controller = Node(
        package="imcic_ros",
        executable="controller_node",
        name="imcic_controller",
        # In launch_ros a later entry wins: the launch's fixed settings first, so that a
        # params_file overrides them, then only the arguments that were given.
        parameters=[
            {
                # The driver's clock: no /clock beside a ros2_control arm.
                "use_sim_time": False,
                # The broadcasters publish states and wrenches on their own: no equal stamps.
                "wrench.pairing": "latest",
                # force_torque_sensor_broadcaster publishes in tool_link, x along link 2.
                "wrench.frame": "tool",
                # A driver's effort is a reading, never the torque the law commanded.
                "effort_feedback": "measured",
                # Nothing moves the arm before the user has tared and chosen the reference.
                "reference.source": "hold",
            },
            *([params_file] if params_file else []),
            given,
            # The arm is the urdf argument's, whatever a params_file says.
            arm,
        ],
        remappings=[("ft_sensor/wrench", "/force_torque_sensor_broadcaster/wrench")],
        output="screen",
    )
    return [
        control_node,
        state_publisher,
        broadcasters,
        _after(broadcasters, [effort], "the broadcasters"),
        _after(effort, [controller, _stop_on_exit(controller)], EFFORT_CONTROLLER),
    ]


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription(
        [
            DeclareLaunchArgument(
                "reference_source",
                default_value="",
                choices=["", "task", "hold", "target"],
                description="imcic_controller's reference.source: the scripted task, the pose at activation "
                "(hold), or ~/target; not given: the params_file's, else hold",
            ),
            DeclareLaunchArgument(
                "autostart",
                default_value="",
                choices=["", "true", "false"],
                description="configure and activate imcic_controller at start; false: it waits for "
                "`ros2 lifecycle set /imcic_controller configure` and `activate`; not given: the "
                "params_file's, else true",
            ),
            DeclareLaunchArgument(
                "params_file",
                default_value="",
                description="a parameter file for imcic_controller (law, gains, impedance, task, ft.*); it "
                "overrides this launch file's fixed settings, and the arguments given override it; "
                "empty: none",
            ),
            DeclareLaunchArgument(
                "thread_priority",
                default_value="",
                description="imcic_controller's SCHED_FIFO priority (-1: 50 on a real-time kernel, as the "
                "controller manager; 0: the normal scheduler; 1-99: that priority on any kernel); not "
                "given: the params_file's, else -1",
            ),
            DeclareLaunchArgument(
                "cpu_dma_latency",
                default_value="",
                description="imcic_controller's PM QoS request in us (-1: none; 0 on a dedicated machine); "
                "not given: the params_file's, else -1",
            ),
            DeclareLaunchArgument(
                "urdf",
                default_value=PLANAR_URDF,
                description="the robot description, with its <ros2_control> block (the driver's plugin, an "
                "effort command interface per joint of the chain, a six-axis F/T <sensor>); another arm's "
                "also goes to imcic_controller as robot_description",
            ),
            DeclareLaunchArgument(
                "base_frame",
                default_value="",
                description="the chain's base link; empty: the URDF's root link",
            ),
            DeclareLaunchArgument(
                "tool_frame",
                default_value="",
                description="the controlled point and the F/T sensor's frame; empty: the frame_id <param> of "
                "the <ros2_control> block's sensor",
            ),
            DeclareLaunchArgument(
                "controllers",
                default_value=os.path.join(SHARE, "config", "ros2_control.yaml"),
                description="the controller manager's and the controllers' parameters; the effort "
                "controller's joints and the F/T broadcaster's sensor come from the urdf",
            ),
            OpaqueFunction(function=_nodes),
        ]
    )
