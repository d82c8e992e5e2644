"""The files for a full ROS 2 install (urdf/imcic_arm.urdf, config/ros2_control.yaml,
launch/*.launch.py) agree with the nodes' parameters and topics.

None of them runs here (no ros2_control, no `ros2 launch`), so each is read as data: the URDF
with ROS's own parser (urdfdom-py) and ElementTree for its <ros2_control> block, the YAML with
PyYAML, the launch files as Python syntax trees. Every number and name is checked against
imcic_ros.core.parameters and imcic_ros.interface, none is written here; and every check is
shown to catch a file that is wrong in one place (`test_each_check_catches_a_wrong_file`).
"""

from __future__ import annotations

import ast
import math
import xml.etree.ElementTree as ET
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from urdf_parser_py.urdf import URDF

from imcic_ros.core.arm import ArmModel
from imcic_ros.core.parameters import CONTROLLER_NODE, RECORDER_NODE, SIM_NODE, defaults, specs, validate
from imcic_ros.core.trajectory import MinimumJerkTrajectory
from imcic_ros.errors import ParameterError
from imcic_ros.interface import (
    BASE_FRAME,
    CLOCK,
    COMMANDS,
    GROUND_TRUTH,
    IMPEDANCE_ERROR,
    JOINT_STATES,
    MARKERS,
    RECORDED_TOPICS,
    REFERENCE,
    WRENCH,
)

ROOT = Path(__file__).resolve().parent.parent
URDF_FILE = ROOT / "urdf" / "imcic_arm.urdf"
CONTROL_FILE = ROOT / "config" / "ros2_control.yaml"
REAL_ARM = ROOT / "launch" / "real_arm.launch.py"
SIM_LAUNCH = ROOT / "launch" / "sim.launch.py"
SIM = defaults(SIM_NODE)
CTL = defaults(CONTROLLER_NODE)

#: The topics each node of imcic_ros publishes or subscribes to, by their relative names.
NODE_TOPICS: dict[str, set[str]] = {
    CONTROLLER_NODE: {JOINT_STATES, WRENCH, COMMANDS, REFERENCE, IMPEDANCE_ERROR, CLOCK},
    SIM_NODE: {JOINT_STATES, WRENCH, COMMANDS, CLOCK, GROUND_TRUTH, MARKERS, REFERENCE},
    RECORDER_NODE: {t.lstrip("/") for t in RECORDED_TOPICS} | {CLOCK},
}
FORWARD_CONTROLLERS = (
    "forward_command_controller/ForwardCommandController",
    "effort_controllers/JointGroupEffortController",
)
FT_BROADCASTER = "force_torque_sensor_broadcaster/ForceTorqueSensorBroadcaster"
FT_AXES = [f"{kind}.{axis}" for kind in ("force", "torque") for axis in "xyz"]
#: The spawner's options that take a value (`ros2 run controller_manager spawner -h`).
SPAWNER_VALUED = {
    "-c",
    "--controller-manager",
    "-p",
    "--param-file",
    "--controller-manager-timeout",
    "--switch-timeout",
    "--service-call-timeout",
    "--controller-ros-args",
}


def close(a: float, b: float) -> bool:
    """Equal to the precision the URDF writes its numbers with."""
    return math.isclose(a, b, rel_tol=1e-7, abs_tol=1e-7)


# ---- the files as data ----------------------------------------------------------------------
def controllers(yaml_text: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """(controller_manager's ros__parameters, name → that controller's ros__parameters)."""
    doc = yaml.safe_load(yaml_text)
    manager = doc["controller_manager"]["ros__parameters"]
    own = {name: (doc.get(name) or {}).get("ros__parameters", {}) for name, v in manager.items() if isinstance(v, dict)}
    for name, body in own.items():
        body["type"] = manager[name]["type"]
    return manager, own


def controller_of_type(yaml_text: str, *types: str) -> tuple[str, dict[str, Any]]:
    """The one controller of config/ros2_control.yaml whose type is one of `types`."""
    found = [(name, body) for name, body in controllers(yaml_text)[1].items() if body["type"] in types]
    assert len(found) == 1, f"one controller of type {' or '.join(types)}, found {[n for n, _ in found]}"
    return found[0]


def task_joint_path() -> tuple[np.ndarray, np.ndarray]:
    """Joint angles and velocities (N, 2) along the controller's default task, every 10 ms."""
    arm = ArmModel(tuple(SIM["arm.link_lengths"]), tuple(SIM["arm.link_masses"]))
    task = MinimumJerkTrajectory(CTL["trajectory.times"], CTL["trajectory.x"], CTL["trajectory.y"])
    x, dx, _ = task.sample(np.arange(0.0, task.duration, 0.01))
    q = np.array([arm.inverse_kinematics(p) for p in x])
    dq = np.array([np.linalg.solve(arm.jacobian(qi), v) for qi, v in zip(q, dx, strict=True)])
    return q, dq


@pytest.fixture(scope="module")
def task_path() -> tuple[np.ndarray, np.ndarray]:
    return task_joint_path()


class Launched:
    """A `Node(...)` of a launch file: its keyword arguments as syntax trees."""

    def __init__(self, call: ast.Call) -> None:
        self.kw = {k.arg: k.value for k in call.keywords if k.arg}

    def literal(self, key: str) -> Any:
        return ast.literal_eval(self.kw[key]) if key in self.kw else None

    def parameter_dicts(self) -> Iterator[ast.Dict]:
        """The dict literals among `parameters=[...]` (parameter files are not dicts)."""
        value = self.kw.get("parameters")
        for item in value.elts if isinstance(value, ast.List) else ():
            if isinstance(item, ast.Dict):
                yield item

    def parameters(self) -> dict[str, ast.expr]:
        out: dict[str, ast.expr] = {}
        for d in self.parameter_dicts():
            for key, value in zip(d.keys, d.values, strict=True):
                assert isinstance(key, ast.Constant) and isinstance(key.value, str), ast.dump(d)
                out[key.value] = value
        return out

    def remappings(self) -> list[tuple[str, str]]:
        value = self.kw.get("remappings")
        return [ast.literal_eval(item) for item in value.elts] if isinstance(value, ast.List) else []

    def spawned(self) -> list[str]:
        """The controllers a spawner's `arguments` name (its options and their values left out)."""
        value = self.kw.get("arguments")
        args = [a.value if isinstance(a, ast.Constant) else None for a in getattr(value, "elts", [])]
        return [
            a
            for i, a in enumerate(args)
            if isinstance(a, str) and not a.startswith("-") and (i == 0 or args[i - 1] not in SPAWNER_VALUED)
        ]


def launched(source: str) -> list[Launched]:
    """Every `Node(...)` call of a launch file's source, wherever it is made."""
    tree = ast.parse(source)
    compile(tree, "<launch>", "exec")  # valid Python, as `ros2 launch` executes it
    calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call)]
    return [Launched(c) for c in calls if isinstance(c.func, ast.Name) and c.func.id == "Node"]


def launch_arguments(source: str) -> dict[str, dict[str, Any]]:
    """name → the literal keyword arguments (default_value, choices) of each DeclareLaunchArgument."""
    out = {}
    for n in ast.walk(ast.parse(source)):
        if isinstance(n, ast.Call) and isinstance(n.func, ast.Name) and n.func.id == "DeclareLaunchArgument":
            name = ast.literal_eval(n.args[0])
            kw = {}
            for k in n.keywords:
                try:
                    kw[k.arg] = ast.literal_eval(k.value)
                except ValueError:  # a value computed at launch time (a path in the share folder)
                    kw[k.arg] = None
            out[name] = kw
    return out


# ---- (a) the URDF is the simulated plant ------------------------------------------------------
def check_urdf_plant(urdf_text: str) -> None:
    robot = URDF.from_xml_string(urdf_text)
    assert robot.get_root() == BASE_FRAME
    lengths, masses = SIM["arm.link_lengths"], SIM["arm.link_masses"]
    moving = [j for j in robot.joints if j.type == "revolute"]
    assert [j.name for j in moving] == list(CTL["joints"])
    # The chain: joint1 at the base, joint2 one link length out, the tool at the tip.
    tool = [j for j in robot.joints if j.type == "fixed" and j.parent == moving[1].child]
    assert len(tool) == 1, "one fixed joint at the tip of link 2"
    origins = [j.origin.xyz for j in (*moving, tool[0])]
    assert np.allclose(origins, [[0, 0, 0], [lengths[0], 0, 0], [lengths[1], 0, 0]])
    assert moving[1].parent == moving[0].child and moving[0].parent == BASE_FRAME
    for joint, length, mass in zip(moving, lengths, masses, strict=True):
        assert joint.axis == [0.0, 0.0, 1.0], "planar arm: every joint turns about z"
        inertial = robot.link_map[joint.child].inertial
        assert close(inertial.mass, mass), (joint.child, inertial.mass, mass)
        assert np.allclose(inertial.origin.xyz, [length / 2, 0, 0]), "centre of mass at mid-link"
        rod = mass * length * length / 12.0  # a uniform rod about its centre
        i = inertial.inertia
        assert close(i.izz, rod) and close(i.iyy, rod), (joint.child, i.izz, rod)
        assert i.ixx == i.ixy == i.ixz == i.iyz == 0.0


def check_urdf_limits(urdf_text: str, task: tuple[np.ndarray, np.ndarray]) -> None:
    robot = URDF.from_xml_string(urdf_text)
    q, dq = task
    for k, name in enumerate(CTL["joints"]):
        limit = robot.joint_map[name].limit
        assert limit.effort == CTL["effort_limit"], (name, limit.effort)
        assert limit.lower < q[:, k].min() and q[:, k].max() < limit.upper, (name, q[:, k].min(), q[:, k].max())
        # The velocity limit leaves the task a factor 2 at least: a limiter never acts on it.
        assert 2.0 * np.abs(dq[:, k]).max() < limit.velocity, (name, np.abs(dq[:, k]).max())


def test_the_urdf_is_the_simulated_plant() -> None:
    check_urdf_plant(URDF_FILE.read_text())


def test_the_urdf_joint_limits_hold_the_task_and_the_effort_limit(task_path: tuple[np.ndarray, np.ndarray]) -> None:
    check_urdf_limits(URDF_FILE.read_text(), task_path)


# ---- (b) the <ros2_control> block --------------------------------------------------------------
def check_ros2_control_block(urdf_text: str, yaml_text: str) -> None:
    root = ET.fromstring(urdf_text)
    (block,) = root.findall("ros2_control")
    assert (block.findtext("hardware/plugin") or "").strip(), "a hardware plugin"
    start = {}
    for joint in block.findall("joint"):
        commands = [c.get("name") for c in joint.findall("command_interface")]
        assert commands == ["effort"], (joint.get("name"), commands)
        states = [s.get("name") for s in joint.findall("state_interface")]
        assert states == ["position", "velocity", "effort"], (joint.get("name"), states)
        cmd = joint.find("command_interface")
        assert cmd is not None
        bounds = {p.get("name"): float(p.text or "nan") for p in cmd.findall("param")}
        assert bounds == {"min": -CTL["effort_limit"], "max": CTL["effort_limit"]}, bounds
        initial = joint.find("state_interface[@name='position']/param[@name='initial_value']")
        start[joint.get("name")] = float(initial.text or "nan") if initial is not None else math.nan
    assert list(start) == list(CTL["joints"]), "effort commands for exactly the controller's joints, in order"
    # The mock starts at the task's start: the simulator's initial pose, q2 > 0.
    arm = ArmModel(tuple(SIM["arm.link_lengths"]), tuple(SIM["arm.link_masses"]))
    start_q = arm.inverse_kinematics(np.asarray(SIM["initial_position"]))
    assert np.allclose(list(start.values()), start_q, atol=1e-7), (start, start_q)

    (sensor,) = block.findall("sensor")
    assert [s.get("name") for s in sensor.findall("state_interface")] == FT_AXES
    _, ft = controller_of_type(yaml_text, FT_BROADCASTER)
    assert sensor.get("name") == ft["sensor_name"]
    assert sensor.findtext("param[@name='frame_id']") == ft["frame_id"]
    # That frame is the tip: the child of the fixed joint at the end of link 2.
    robot = URDF.from_xml_string(urdf_text)
    tip = [j for j in robot.joints if j.child == ft["frame_id"]]
    assert len(tip) == 1 and tip[0].type == "fixed" and tip[0].parent == robot.joint_map[CTL["joints"][1]].child


def test_the_ros2_control_block_commands_the_controllers_joints_and_names_the_ft_sensor() -> None:
    check_ros2_control_block(URDF_FILE.read_text(), CONTROL_FILE.read_text())


# ---- (c) config/ros2_control.yaml ---------------------------------------------------------------
def check_controllers_file(yaml_text: str) -> None:
    manager, own = controllers(yaml_text)
    assert manager["update_rate"] == round(1.0 / CTL["control_period"]), manager["update_rate"]
    types = sorted(body["type"] for body in own.values())
    assert len(types) == 3 and {"joint_state_broadcaster/JointStateBroadcaster", FT_BROADCASTER} <= set(types), types
    name, effort = controller_of_type(yaml_text, *FORWARD_CONTROLLERS)
    assert effort["joints"] == CTL["joints"]
    assert effort.get("interface_name", "effort") == "effort"
    assert f"{name}/commands" == COMMANDS, "the forward controller listens on ~/commands"


def test_the_controllers_file_runs_at_the_control_rate_and_takes_the_controllers_commands() -> None:
    check_controllers_file(CONTROL_FILE.read_text())


# ---- (d) the launch files ------------------------------------------------------------------------
def check_launch_file(source: str, yaml_text: str) -> tuple[set[str], set[str]]:
    """Check every imcic_ros node and every spawner that the launch file starts; return the
    names of those nodes and of the controllers spawned."""
    _, own = controllers(yaml_text)
    names, spawned = set(), set()
    for node in launched(source):
        if node.literal("package") == "controller_manager" and node.literal("executable") == "spawner":
            these = node.spawned()
            assert these and set(these) <= set(own), (these, sorted(own))
            spawned |= set(these)
        if node.literal("package") != "imcic_ros":
            continue
        name = node.literal("name")
        assert name in NODE_TOPICS, f"an imcic_ros node is started by its own name, got {name!r}"
        names.add(name)
        table = specs(name)
        for key, value in node.parameters().items():
            assert key in table or key == "use_sim_time" or key.startswith("qos_overrides."), (name, key)
            if key in table and isinstance(value, ast.Constant):
                validate(table[key], value.value)
        for topic, target in node.remappings():
            assert topic in NODE_TOPICS[name], (name, topic)
            if topic == WRENCH:
                ft_name, _ = controller_of_type(yaml_text, FT_BROADCASTER)
                assert target == f"/{ft_name}/wrench", target
    return names, spawned


def check_real_arm(source: str, yaml_text: str) -> None:
    assert check_launch_file(source, yaml_text) == ({CONTROLLER_NODE}, set(controllers(yaml_text)[1]))
    (controller,) = [n for n in launched(source) if n.literal("name") == CONTROLLER_NODE]
    given = {k: v.value for k, v in controller.parameters().items() if isinstance(v, ast.Constant)}
    assert given["use_sim_time"] is False
    assert given["wrench.pairing"] == "latest" and given["effort_feedback"] == "measured"
    assert dict(controller.remappings()).get(WRENCH), "the broadcaster's wrench remapped onto ft_sensor/wrench"
    args = launch_arguments(source)
    source_spec = specs(CONTROLLER_NODE)["reference.source"]
    assert args["reference_source"]["default_value"] == source_spec.default
    assert set(args["reference_source"]["choices"]) == set(source_spec.choices or ())
    assert args["autostart"]["default_value"] == str(CTL["autostart"]).lower()


def check_sim_launch(source: str, yaml_text: str) -> None:
    assert check_launch_file(source, yaml_text) == ({SIM_NODE, CONTROLLER_NODE, RECORDER_NODE}, set())
    choices = launch_arguments(source)["profile"]["choices"]
    assert {"paper", "realistic", "driver"} <= set(choices)
    for profile in choices:
        assert profile == "driver" or (ROOT / "config" / f"{profile}.yaml").is_file(), profile


def test_the_real_arm_launch_gives_the_controller_its_parameters_and_the_wrench() -> None:
    check_real_arm(REAL_ARM.read_text(), CONTROL_FILE.read_text())


def test_the_sim_launch_starts_the_three_nodes_with_known_parameters() -> None:
    check_sim_launch(SIM_LAUNCH.read_text(), CONTROL_FILE.read_text())


# ---- (e) the install ------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "relative", ["urdf/imcic_arm.urdf", "config/ros2_control.yaml", "launch/real_arm.launch.py", "launch/sim.launch.py"]
)
def test_the_package_share_holds_the_file(relative: str) -> None:
    """In the ament prefix the tests run against (make venv installs the package into .venv)."""
    from ament_index_python.packages import get_package_share_directory

    installed = Path(get_package_share_directory("imcic_ros")) / relative
    assert installed.is_file(), f"{installed} is missing: setup.py's data_files, then make venv"
    assert installed.read_text() == (ROOT / relative).read_text(), f"{installed} is stale: make venv"


# ---- every check can fail ---------------------------------------------------------------------------
def _urdf(text: str) -> None:
    check_urdf_plant(text)
    check_urdf_limits(text, task_joint_path())
    check_ros2_control_block(text, CONTROL_FILE.read_text())


def _real_arm(text: str) -> None:
    check_real_arm(text, CONTROL_FILE.read_text())


def _sim_launch(text: str) -> None:
    check_sim_launch(text, CONTROL_FILE.read_text())


#: what is wrong → (the file, a piece of it, what it becomes, the check that must catch it).
WRONG: dict[str, tuple[Path, str, str, Callable[[str], None]]] = {
    "a joint name": (URDF_FILE, '<joint name="joint2"', '<joint name="elbow"', _urdf),
    "a mass": (URDF_FILE, '<mass value="6.82"/>', '<mass value="6.14"/>', _urdf),
    "an inertia": (URDF_FILE, 'izz="0.04912446"', 'izz="0.0491"', _urdf),
    "a link length": (URDF_FILE, '<origin xyz="0.35 0 0"', '<origin xyz="0.36 0 0"', _urdf),
    "an effort limit": (URDF_FILE, 'effort="300.0"', 'effort="200.0"', _urdf),
    "a velocity limit": (URDF_FILE, 'velocity="2.0"', 'velocity="0.5"', _urdf),
    "a position command": (URDF_FILE, 'command_interface name="effort"', 'command_interface name="position"', _urdf),
    "the sensor's frame": (URDF_FILE, ">tool_link</param>", ">link2</param>", _urdf),
    "the update rate": (CONTROL_FILE, "update_rate: 1000", "update_rate: 500", check_controllers_file),
    "the command topic": (CONTROL_FILE, "effort_controller", "torque_controller", check_controllers_file),
    "the controller's joints": (CONTROL_FILE, "      - joint2\n", "      - joint3\n", check_controllers_file),
    "an unknown parameter": (REAL_ARM, '"wrench.pairing": "latest"', '"wrench.pair": "latest"', _real_arm),
    "an invalid value": (REAL_ARM, '"effort_feedback": "measured"', '"effort_feedback": "read"', _real_arm),
    "a remap onto no topic": (REAL_ARM, '("ft_sensor/wrench", ', '("ft/wrench", ', _real_arm),
    "a controller not configured": (REAL_ARM, '"force_torque_sensor_broadcaster",\n', '"ft_broadcaster",\n', _real_arm),
    "a node name": (SIM_LAUNCH, 'name="imcic_sim"', 'name="sim"', _sim_launch),
    "a recorder parameter": (SIM_LAUNCH, '{"output": bag}', '{"bag": bag}', _sim_launch),
}


@pytest.mark.parametrize("what", sorted(WRONG))
def test_each_check_catches_a_wrong_file(what: str) -> None:
    path, old, new, check = WRONG[what]
    text = path.read_text()
    assert old in text, f"{path.name} no longer holds {old!r}: update this case"
    with pytest.raises((AssertionError, ParameterError)):
        check(text.replace(old, new))
