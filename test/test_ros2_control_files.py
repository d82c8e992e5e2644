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
#: The effort controller's type: a forward controller that zeros its joints' efforts when it is
#: deactivated (ForwardCommandController holds the last command).
EFFORT_GROUP = "effort_controllers/JointGroupEffortController"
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


def module_constants(tree: ast.Module) -> dict[str, Any]:
    """name → value of every module-level `NAME = <literal>` of a launch file."""
    out = {}
    for n in tree.body:
        if isinstance(n, ast.Assign) and len(n.targets) == 1 and isinstance(n.targets[0], ast.Name):
            try:
                out[n.targets[0].id] = ast.literal_eval(n.value)
            except ValueError:  # computed at launch time
                continue
    return out


def strings(value: ast.expr | None, constants: dict[str, Any]) -> list[str | None]:
    """The items of a list literal, each a string constant or a module constant's value; None
    for an item computed at launch time."""
    out: list[str | None] = []
    for item in getattr(value, "elts", []):
        if isinstance(item, ast.Constant) and isinstance(item.value, str):
            out.append(item.value)
        elif isinstance(item, ast.Name) and isinstance(constants.get(item.id), str):
            out.append(constants[item.id])
        else:
            out.append(None)
    return out


class Launched:
    """A `Node(...)` of a launch file: its keyword arguments as syntax trees."""

    def __init__(self, call: ast.Call, constants: dict[str, Any]) -> None:
        self.kw = {k.arg: k.value for k in call.keywords if k.arg}
        self.constants = constants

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
        args = strings(self.kw.get("arguments"), self.constants)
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
    constants = module_constants(tree)
    return [Launched(c, constants) for c in calls if called(c, "Node")]


def called(node: ast.AST, name: str) -> bool:
    return isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == name


def launch_arguments(source: str) -> dict[str, dict[str, Any]]:
    """name → the literal keyword arguments (default_value, choices) of each DeclareLaunchArgument."""
    out = {}
    for n in ast.walk(ast.parse(source)):
        if called(n, "DeclareLaunchArgument"):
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
        # The controller saturates below the arm's own limit, and its joint limits are the URDF's.
        assert CTL["effort_limit"][k] <= limit.effort, (name, limit.effort, CTL["effort_limit"])
        assert (CTL["joint_limits.lower"][k], CTL["joint_limits.upper"][k]) == (limit.lower, limit.upper), name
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
    robot = URDF.from_xml_string(urdf_text)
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
        effort = robot.joint_map[joint.get("name")].limit.effort
        assert bounds == {"min": -effort, "max": effort}, bounds  # the hardware's clamp: the arm's own limit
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
    # mock_components leaves a state without initial_value at NaN, and the controller drops every
    # state and wrench that holds one.
    for owner in (*block.findall("joint"), sensor):
        for state in owner.findall("state_interface"):
            text = state.findtext("param[@name='initial_value']")
            where = f"{owner.get('name')}/{state.get('name')}"
            assert text is not None, f'{where}: give it <param name="initial_value">'
            assert math.isfinite(float(text)), f"{where}: initial_value {text} is not a finite number"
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
    name, effort = controller_of_type(yaml_text, EFFORT_GROUP)
    assert effort["joints"] == CTL["joints"]
    # The type sets interface_name to effort over any value of the file: one there would mislead.
    assert set(effort) == {"type", "joints"}, f"{name}: only `joints`, got {sorted(effort)}"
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


#: The type names of GIVEN_ONLY's values → the parameters' kinds.
LAUNCH_KINDS = {"str": "string", "bool": "bool", "int": "integer"}
#: `ros2 control switch_controllers`: the verb of ros2controlcli, its options that take a value.
SWITCH = ["ros2", "control", "switch_controllers"]


def given_only(tree: ast.Module) -> dict[str, tuple[str, str]]:
    """real_arm.launch.py's GIVEN_ONLY: argument → (parameter, the name of its value's type)."""
    for n in tree.body:
        target = n.target if isinstance(n, ast.AnnAssign) else n.targets[0] if isinstance(n, ast.Assign) else None
        if isinstance(target, ast.Name) and target.id == "GIVEN_ONLY" and isinstance(n.value, ast.Dict):
            out = {}
            for key, value in zip(n.value.keys, n.value.values, strict=True):
                assert isinstance(key, ast.Constant) and isinstance(value, ast.Tuple), ast.dump(value)
                parameter, kind = value.elts
                assert isinstance(kind, ast.Name), ast.dump(kind)
                out[key.value] = (ast.literal_eval(parameter), kind.id)
            return out
    raise AssertionError("GIVEN_ONLY: the arguments that set a parameter only when they are given")


def given_variable(tree: ast.Module) -> str:
    """The dict that a `for argument, ... in GIVEN_ONLY.items()` fills only `if` the argument's
    value (`LaunchConfiguration(argument)`) is not empty, each with a ParameterValue of that
    substitution (launch_ros refuses a plain string for an int or a bool)."""
    for loop in ast.walk(tree):
        if not (isinstance(loop, ast.For) and "GIVEN_ONLY" in ast.unparse(loop.iter)):
            continue
        argument = ast.unparse(loop.target.elts[0] if isinstance(loop.target, ast.Tuple) else loop.target)
        values = {
            n.targets[0].id
            for n in loop.body
            if isinstance(n, ast.Assign)
            and isinstance(n.targets[0], ast.Name)
            and f"LaunchConfiguration({argument})" in ast.unparse(n.value)
        }
        tests = {*values, *(f"{v}.perform(context)" for v in values)}
        for branch in loop.body:
            if isinstance(branch, ast.If) and ast.unparse(branch.test) in tests:
                for n in branch.body:
                    if isinstance(n, ast.Assign) and isinstance(n.targets[0], ast.Subscript):
                        assert isinstance(n.targets[0].value, ast.Name)
                        typed = n.value
                        assert called(typed, "ParameterValue") and ast.unparse(typed.args[0]) in values, (
                            f"{ast.unparse(n)}: a ParameterValue of the LaunchConfiguration, converted at launch"
                        )
                        return n.targets[0].value.id
    raise AssertionError("a `for` over GIVEN_ONLY that sets a parameter only if its argument's value is not empty")


def parameter_order(node: Launched, given: str) -> list[str]:
    """What each item of the node's `parameters=[...]` is: the fixed settings (a dict literal),
    the params_file, or the arguments given."""
    value = node.kw.get("parameters")
    out = []
    for item in value.elts if isinstance(value, ast.List) else ():
        names = {n.id for n in ast.walk(item) if isinstance(n, ast.Name)}
        out.append(
            "fixed"
            if isinstance(item, ast.Dict)
            else "params_file"
            if "params_file" in names
            else "given"
            if names == {given}
            else ast.unparse(item)
        )
    return out


def stops_on_exit(tree: ast.Module, constants: dict[str, Any]) -> list[tuple[Launched, list[str | None]]]:
    """(the node, the command) of each function that runs a command from an OnProcessExit of
    the node it is called with."""
    nodes = {
        n.targets[0].id: Launched(n.value, constants)
        for n in ast.walk(tree)
        if isinstance(n, ast.Assign) and isinstance(n.targets[0], ast.Name) and called(n.value, "Node")
    }
    out = []
    for f in [n for n in tree.body if isinstance(n, ast.FunctionDef)]:
        exits = [c for c in ast.walk(f) if called(c, "OnProcessExit")]
        runs = [c for c in ast.walk(f) if called(c, "ExecuteProcess")]
        if not (exits and runs):
            continue
        targets = [k.value for c in exits for k in c.keywords if k.arg == "target_action"]
        assert [t.id for t in targets if isinstance(t, ast.Name)] == [f.args.args[0].arg], ast.unparse(f)
        for call in [c for c in ast.walk(tree) if called(c, f.name)]:
            (node,) = call.args
            assert isinstance(node, ast.Name) and node.id in nodes, ast.unparse(call)
            for run in runs:
                out.append((nodes[node.id], strings(next(k.value for k in run.keywords if k.arg == "cmd"), constants)))
    return out


def option(args: list[str | None], *names: str) -> list[str | None]:
    """The values that follow the first of `names` in `args`, up to the next option."""
    at = next((i for i, a in enumerate(args) if a in names), None)
    if at is None:
        return []
    rest = args[at + 1 :]
    end = next((i for i, a in enumerate(rest) if isinstance(a, str) and a.startswith("-")), len(rest))
    return rest[:end]


def check_real_arm(source: str, yaml_text: str) -> None:
    assert check_launch_file(source, yaml_text) == ({CONTROLLER_NODE}, set(controllers(yaml_text)[1]))
    tree = ast.parse(source)
    (controller,) = [n for n in launched(source) if n.literal("name") == CONTROLLER_NODE]
    fixed = {k: v.value for k, v in controller.parameters().items() if isinstance(v, ast.Constant)}
    assert fixed["use_sim_time"] is False
    assert fixed["wrench.pairing"] == "latest" and fixed["effort_feedback"] == "measured"
    assert fixed["reference.source"] == "hold", "nothing moves the arm before the user has chosen the reference"
    assert dict(controller.remappings()).get(WRENCH), "the broadcaster's wrench remapped onto ft_sensor/wrench"
    # launch_ros: a later entry wins. The params_file overrides the fixed settings, the
    # arguments given override both.
    order = parameter_order(controller, given_variable(tree))
    assert order == ["fixed", "params_file", "given", "arm"], order
    # The arm from the urdf argument (another than the planar one): its parameters are the
    # controller's, and they come last, so that no params_file puts another arm beside it.
    (arm,) = [
        n.value
        for f in ast.walk(tree)
        if isinstance(f, ast.FunctionDef) and f.name == "_arm_controllers"
        for n in ast.walk(f)
        if isinstance(n, ast.Assign) and isinstance(n.targets[0], ast.Name) and n.targets[0].id == "arm"
    ]
    assert isinstance(arm, ast.Dict), ast.dump(arm)
    arm_names = [ast.literal_eval(k) for k in arm.keys if k is not None]
    table = specs(CONTROLLER_NODE)
    assert arm_names and all(name in table for name in arm_names), (arm_names, "imcic_controller's parameters")
    assert {"robot_description", "base_frame", "tool_frame"} <= set(arm_names), arm_names

    args, table = launch_arguments(source), specs(CONTROLLER_NODE)
    for argument, (parameter, kind) in given_only(tree).items():
        assert parameter in table, f"{argument} sets {parameter!r}, which imcic_controller does not have"
        spec = table[parameter]
        assert LAUNCH_KINDS.get(kind) == spec.kind, (parameter, kind, spec.kind)
        assert args[argument]["default_value"] == "", f"{argument}: default '' (not given), so the params_file decides"
        values = list(spec.choices or ()) or (["true", "false"] if spec.kind == "bool" else [])
        if values:
            assert set(args[argument]["choices"]) == {"", *values}, (argument, args[argument]["choices"])
        assert parameter not in fixed or parameter == "reference.source", f"{parameter}: set by {argument} only"

    # imcic_controller's exit, for any reason, deactivates the effort controller, which zeros
    # the joints' efforts; through the controller manager that the spawners use.
    effort_name, _ = controller_of_type(yaml_text, EFFORT_GROUP)
    managers = {
        tuple(option(strings(n.kw.get("arguments"), n.constants), "-c", "--controller-manager"))
        for n in launched(source)
        if n.literal("executable") == "spawner"
    }
    stops = [
        cmd for node, cmd in stops_on_exit(tree, module_constants(tree)) if node.literal("name") == CONTROLLER_NODE
    ]
    assert len(stops) == 1, f"one OnProcessExit of {CONTROLLER_NODE} that deactivates {effort_name}, got {stops}"
    (cmd,) = stops
    assert cmd[: len(SWITCH)] == SWITCH, cmd
    assert option(cmd, "--deactivate") == [effort_name] and not option(cmd, "--activate"), cmd
    assert managers == {tuple(option(cmd, "-c", "--controller-manager"))}, (managers, cmd)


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


_cm = check_controllers_file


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
    "a state without an initial value": (URDF_FILE, '<param name="initial_value">0.0</param>', "", _urdf),
    "a NaN initial value": (URDF_FILE, '"initial_value">0.0<', '"initial_value">nan<', _urdf),
    "the update rate": (CONTROL_FILE, "update_rate: 1000", "update_rate: 500", check_controllers_file),
    "the command topic": (CONTROL_FILE, "effort_controller", "torque_controller", check_controllers_file),
    "the controller's joints": (CONTROL_FILE, "      - joint2\n", "      - joint3\n", check_controllers_file),
    "a holding controller": (CONTROL_FILE, "effort_controllers/JointGroupEffort", "forward_command_controller/x", _cm),
    "an overridden parameter": (CONTROL_FILE, "- joint2\n", "- joint2\n    interface_name: velocity\n", _cm),
    "an unknown parameter": (REAL_ARM, '"wrench.pairing": "latest"', '"wrench.pair": "latest"', _real_arm),
    "an invalid value": (REAL_ARM, '"effort_feedback": "measured"', '"effort_feedback": "read"', _real_arm),
    "a remap onto no topic": (REAL_ARM, '("ft_sensor/wrench", ', '("ft/wrench", ', _real_arm),
    "a controller not configured": (REAL_ARM, '"force_torque_sensor_broadcaster",\n', '"ft_broadcaster",\n', _real_arm),
    "a moving default reference": (REAL_ARM, '"reference.source": "hold"', '"reference.source": "task"', _real_arm),
    "a default": (REAL_ARM, 'priority",\n                default_value="', 'priority", default_value="-1', _real_arm),
    "an argument's choice the node lacks": (REAL_ARM, '"hold", "target"]', '"hold", "goal"]', _real_arm),
    "an argument onto no parameter": (REAL_ARM, '("cpu_dma_latency", int)', '("dma_latency", int)', _real_arm),
    "an argument of the wrong type": (REAL_ARM, '("thread_priority", int)', '("thread_priority", str)', _real_arm),
    "a string for an int": (
        REAL_ARM,
        "ParameterValue(value, value_type",
        "ParameterValue(str(value), value_type",
        _real_arm,
    ),
    "an argument set whether given or not": (REAL_ARM, "if value.perform(context):", "if True:", _real_arm),
    "params_file first": (REAL_ARM, "[\n            {\n", "[\n            params_file,\n            {\n", _real_arm),
    "the params_file last": (REAL_ARM, "given,\n", "given,\n            params_file,\n", _real_arm),
    "no stop on the controller's exit": (REAL_ARM, '"--deactivate",', '"--activate",', _real_arm),
    "another controller stopped": (REAL_ARM, '",\n            EFFORT_CONTROLLER', '", "x"', _real_arm),
    "a stop on another process's exit": (REAL_ARM, "_stop_on_exit(controller)", "_stop_on_exit(effort)", _real_arm),
    "a stop through another manager": (REAL_ARM, "CONTROLLER_MANAGER,\n        ],", '"/cm",\n        ],', _real_arm),
    "the arm before the params_file": (REAL_ARM, "            arm,\n        ],", "        ],", _real_arm),
    "an arm parameter the node lacks": (REAL_ARM, '"tool_frame": hardware', '"tool_link": hardware', _real_arm),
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
