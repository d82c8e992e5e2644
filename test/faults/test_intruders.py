"""Commands come from the controller, or from nobody: a second publisher on the command topic
or on the sensor topics is a fault, refused (commands) or reported (states)."""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any

import pytest
from ros_probe import exe
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from imcic_ros.experiment import run_experiment
from imcic_ros.interface import command_label, parse_command_label
from imcic_ros.sim.simulation import simulate
from sim_node.command_gate import UNKNOWN_NODE_NAME, describe_publishers

pytestmark = pytest.mark.ros

DURATION = 2.0


def test_labels_name_the_source_and_the_answered_stamp() -> None:
    label = command_label("/arm2/imcic_controller", 12, 345_000_000)
    assert label == "/arm2/imcic_controller 12.345000000"
    assert parse_command_label(label) == ("/arm2/imcic_controller", 12_345_000_000)
    for other in ("", "rogue", "/imcic_controller 12.3", "/imcic_controller x.000000000"):
        assert parse_command_label(other) is None


def test_publishers_are_named_by_node_and_one_not_discovered_yet_is_said_so() -> None:
    def info(name: str, namespace: str) -> Any:
        return type("Info", (), {"node_name": name, "node_namespace": namespace})()

    infos = [info("imcic_controller", "/arm2"), info(UNKNOWN_NODE_NAME, "_NODE_NAMESPACE_UNKNOWN_"),
             info("rogue", "/")]
    text = describe_publishers("/arm2/effort_controller/commands", infos)
    assert text == ("publishers on /arm2/effort_controller/commands: /arm2/imcic_controller, /rogue, "
                    "a node not discovered yet")
    assert describe_publishers("/t", []) == "publishers on /t: none left"


def test_a_rogue_publisher_does_not_drive_the_arm(ros_env: dict[str, str], ros_node: Any, tmp_path: Path) -> None:
    # Another process on the domain publishes [50, -50] N·m at about 1 kHz for the whole run.
    rogue = ros_node.create_publisher(Float64MultiArray, "/effort_controller/commands", 10)
    stop = threading.Event()

    def flood() -> None:
        msg = Float64MultiArray(data=[50.0, -50.0])
        while not stop.is_set():
            rogue.publish(msg)
            time.sleep(0.001)

    thread = threading.Thread(target=flood, daemon=True)
    thread.start()
    try:
        sim = {"duration": DURATION, "command_timeout": 10.0}
        result = run_experiment(tmp_path / "run", sim=sim, record=False, progress=False,
                                domain_id=int(ros_env["ROS_DOMAIN_ID"]))
    finally:
        stop.set()
        thread.join(timeout=5.0)
    stats = result.sim_stats
    offline = simulate({}, {}, duration=DURATION + 0.001)  # its last row: the state at t = DURATION
    assert stats["final_q"] == offline.q[-1].tolist() and stats["final_dq"] == offline.dq[-1].tolist()
    assert stats["foreign_commands"] >= 10, stats  # refused and counted (~1 kHz; fewer under load)
    assert stats["zero_torque_steps"] == 0 and stats["fresh_steps"] == stats["steps"]
    log = result.log("sim")
    assert "that are not /imcic_controller's" in log  # said during the run (its node may be unknown yet)
    summary = next(line for line in log.splitlines() if "command(s) in all that are not" in line)
    assert f"refused {stats['foreign_commands']} command(s) in all" in summary, summary
    assert "/imcic_test_probe" in summary, summary  # who, named once the graph knows it


def test_the_controller_reports_a_second_state_publisher(
    ros_env: dict[str, str], ros_node: Any, start_process: Any
) -> None:
    ctl = start_process(exe("controller_node"), env=ros_env, name="controller")
    first = ros_node.create_publisher(JointState, "/joint_states", 10)
    second = ros_node.create_publisher(JointState, "/joint_states", 10)
    msg = JointState(name=["joint1", "joint2"], position=[0.3, 1.9], velocity=[0.0, 0.0], effort=[0.0, 0.0])
    deadline = time.monotonic() + 30.0
    log = ""
    while time.monotonic() < deadline:
        for pub in (first, second):
            pub.publish(msg)
        time.sleep(0.05)
        log = start_process.log(ctl)
        if "publishers on /joint_states" in log:
            break
    assert "2 publishers on /joint_states" in log and "one driver or simulator is expected" in log, log
