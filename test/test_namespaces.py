"""Names relative to a namespace: interface.py's helpers, bags of runs under a namespace, and two
complete experiments side by side in one ROS domain under /arm1 and /arm2 that never see each
other's topics (each equals the in-process runner for its own parameters, bit for bit)."""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from imcic_ros.bags import BagError, read_recording
from imcic_ros.bags.writer import (
    GROUND_TRUTH_TOPIC,
    RUN_TOPICS,
    TOPICS,
    BagWriter,
    ground_truth_topic,
    run_namespaces,
    run_topics,
    topic_type,
)
from imcic_ros.core.sim_time import to_stamp
from imcic_ros.errors import ParameterError
from imcic_ros.experiment import Change, run_experiment, session
from imcic_ros.interface import (
    PARAMETER_EVENTS,
    RECORDED_TOPICS,
    ROSOUT,
    clock_remap,
    namespace_arguments,
    namespace_of,
    qualified,
    validated_namespace,
)

ros = pytest.mark.ros
GLOBAL_TOPICS = {PARAMETER_EVENTS, ROSOUT}


# ---- names -----------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("given", "want"), [("", ""), ("/", ""), ("/arm2", "/arm2"), ("arm2", "/arm2"), ("/a/b_1", "/a/b_1")]
)
def test_a_namespace_is_normalised_as_ros_resolves_it(given: str, want: str) -> None:
    assert validated_namespace(given) == want


@pytest.mark.parametrize("bad", ["//arm", "/arm2/", "/a//b", "/2arm", "/arm 2", "/arm-2", "/~", "/{node}"])
def test_a_bad_namespace_is_refused_with_what_is_allowed(bad: str) -> None:
    with pytest.raises(ParameterError, match=r"letters, digits and underscores.*e\.g\. /arm2"):
        validated_namespace(bad)


def test_relative_names_resolve_in_a_namespace_and_the_clock_needs_its_remap() -> None:
    assert qualified("", "joint_states") == "/joint_states"
    assert qualified("/arm2", "joint_states") == "/arm2/joint_states"
    assert namespace_arguments("") == [] and clock_remap("") == []
    assert namespace_arguments("arm2") == ["-r", "__ns:=/arm2", "-r", "/clock:=/arm2/clock"]
    assert namespace_of("/arm2/imcic/reference", "imcic/reference") == "/arm2"
    assert namespace_of("/imcic/reference", "imcic/reference") == ""
    assert namespace_of("/arm2/ximcic/reference", "imcic/reference") is None
    assert run_topics("/arm2") == ("/arm2/joint_states", "/arm2/ft_sensor/wrench", "/arm2/imcic/reference")
    assert ground_truth_topic("/arm2") == "/arm2/imcic/ground_truth"
    # The root's names stay what they were.
    assert RUN_TOPICS == run_topics() == ("/joint_states", "/ft_sensor/wrench", "/imcic/reference")
    assert GROUND_TRUTH_TOPIC == "/imcic/ground_truth" and TOPICS["/clock"] == "rosgraph_msgs/msg/Clock"


def test_recorded_topics_are_relative_but_the_graphs_own_are_global() -> None:
    relative = [t for t in RECORDED_TOPICS if not t.startswith("/")]
    assert set(RECORDED_TOPICS) - set(relative) == GLOBAL_TOPICS
    assert {"joint_states", "clock", "imcic/ground_truth"} <= set(relative)
    assert topic_type("/arm2/joint_states") == topic_type("joint_states") == "sensor_msgs/msg/JointState"
    assert topic_type("/arm2/clock") == "rosgraph_msgs/msg/Clock"
    assert topic_type("/parameter_events") == "rcl_interfaces/msg/ParameterEvent"
    assert topic_type("/arm2/parameter_events") is None, "the parameter events are global"
    assert topic_type("/arm2/chatter") is None
    assert run_namespaces(["/arm2/joint_states", "/arm1/imcic/reference", "/parameter_events", "/clock"]) == [
        "/arm1",
        "/arm2",
    ]


def test_every_node_says_how_to_move_it_into_a_namespace(capsys: pytest.CaptureFixture[str]) -> None:
    from imcic_ros.nodes.controller_node import main as controller_main
    from imcic_ros.nodes.recorder_node import main as recorder_main
    from sim_node.node import main as sim_main

    for main in (sim_main, controller_main, recorder_main):
        assert main(["node", "--help"]) == 0
        text = capsys.readouterr().out
        assert "ros2 run imcic_ros sim_node --ros-args -r __ns:=/arm2 -r /clock:=/arm2/clock" in text
        assert 'run_experiment(..., namespace="/arm2")' in text and "imcic run --namespace /arm2" in text


def test_a_bad_namespace_stops_a_run_before_anything_starts(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(*args: Any, **kwargs: Any) -> Any:
        raise AssertionError("a process was started")

    monkeypatch.setattr(session, "start", refuse)
    monkeypatch.setattr(session, "Monitor", refuse)
    with pytest.raises(ParameterError, match="namespace '/arm 2' has the name 'arm 2'"):
        run_experiment(tmp_path / "run", sim={"duration": 1.5}, namespace="/arm 2")
    assert not (tmp_path / "run").exists()


# ---- bags of runs under a namespace ------------------------------------------------------------
def _event(store: Any, node: str, values: dict[str, Any]) -> bytes:
    """`node`'s ParameterEvent announcing `values` (str or float) as new parameters."""
    ty = store.types
    empty = {
        "bool_value": False,
        "integer_value": 0,
        "byte_array_value": np.zeros(0, dtype=np.uint8),
        "bool_array_value": np.zeros(0, dtype=bool),
        "integer_array_value": np.zeros(0, dtype=np.int64),
        "double_array_value": np.zeros(0, dtype=np.float64),
        "string_array_value": [],
    }

    def value(v: Any) -> Any:
        if isinstance(v, str):
            return ty["rcl_interfaces/msg/ParameterValue"](type=4, double_value=0.0, string_value=v, **empty)
        return ty["rcl_interfaces/msg/ParameterValue"](type=3, double_value=float(v), string_value="", **empty)

    event = ty["rcl_interfaces/msg/ParameterEvent"](
        stamp=ty["builtin_interfaces/msg/Time"](sec=0, nanosec=0),
        node=node,
        new_parameters=[ty["rcl_interfaces/msg/Parameter"](name=n, value=value(v)) for n, v in values.items()],
        changed_parameters=[],
        deleted_parameters=[],
    )
    return bytes(store.serialize_cdr(event, "rcl_interfaces/msg/ParameterEvent"))


def _write_run(bag: BagWriter, namespace: str, q0: float, steps: int = 10) -> None:
    """`steps` states, wrenches and references of a run under `namespace`, joint 1 at q0 + k·1e-3."""
    store, ty = bag.types, bag.types.types
    js_topic, wrench_topic, ref_topic = run_topics(namespace)
    for topic in (js_topic, wrench_topic, ref_topic):
        bag.add(topic, topic_type(topic) or "")
    vec = ty["geometry_msgs/msg/Vector3"]
    for k in range(steps):
        sec, nanosec = to_stamp(k * 1e-3)
        stamp = ty["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)
        header = ty["std_msgs/msg/Header"](stamp=stamp, frame_id="")
        msgs = {
            js_topic: ty["sensor_msgs/msg/JointState"](
                header=header,
                name=["joint1", "joint2"],
                position=np.array([q0 + k * 1e-3, 1.5]),
                velocity=np.array([1.0, 0.0]),
                effort=np.zeros(2),
            ),
            wrench_topic: ty["geometry_msgs/msg/WrenchStamped"](
                header=header,
                wrench=ty["geometry_msgs/msg/Wrench"](force=vec(x=0.0, y=0.0, z=0.0), torque=vec(x=0.0, y=0.0, z=0.0)),
            ),
            ref_topic: ty["trajectory_msgs/msg/JointTrajectory"](
                header=header,
                joint_names=["x", "y"],
                points=[
                    ty["trajectory_msgs/msg/JointTrajectoryPoint"](
                        positions=np.array([0.3, 0.3]),
                        velocities=np.zeros(2),
                        accelerations=np.zeros(2),
                        effort=np.zeros(0),
                        time_from_start=ty["builtin_interfaces/msg/Duration"](sec=0, nanosec=0),
                    )
                ],
            ),
        }
        for topic, msg in msgs.items():
            bag.write(topic, k * 1_000_000, bytes(store.serialize_cdr(msg, topic_type(topic) or "")))


def _bag(path: Path, runs: dict[str, float], events: dict[str, dict[str, Any]]) -> Path:
    """A bag with a run per namespace → q0, and /parameter_events of node → values."""
    bag = BagWriter(path)
    bag.add(PARAMETER_EVENTS, topic_type(PARAMETER_EVENTS) or "")
    for node, values in events.items():
        bag.write(PARAMETER_EVENTS, 0, _event(bag.types, node, values))
    for namespace, q0 in runs.items():
        _write_run(bag, namespace, q0)
    bag.close()
    return path


def test_a_bag_of_a_run_under_a_namespace_reads_its_own_topics_and_nodes_only(tmp_path: Path) -> None:
    # /parameter_events is global: the other arm's and the root's nodes are in it too.
    events = {
        "/imcic_controller": {"law": "db_ic"},
        "/arm1/imcic_controller": {"law": "im_ic"},
        "/arm2/imcic_controller": {"law": "pb_ic"},
        "/arm2/imcic_sim": {"payload_mass": 6.0},
        "/arm1/imcic_sim": {"payload_mass": 2.0},
    }
    rec = read_recording(_bag(tmp_path / "bag", {"/arm2": 0.25}, events))
    assert rec.namespace == "/arm2"
    assert rec.parameters["/imcic_controller"]["law"] == "pb_ic"
    assert rec.parameters["/imcic_sim"]["payload_mass"] == 6.0
    assert len(rec.q) == 10 and rec.q[3, 0] == pytest.approx(0.253, abs=1e-15)
    assert rec.notes == [], "the run's own nodes were found"


def test_a_bag_with_runs_under_two_namespaces_needs_one_named(tmp_path: Path) -> None:
    events = {"/arm1/imcic_controller": {"law": "im_ic"}, "/arm2/imcic_controller": {"law": "pb_ic"}}
    path = _bag(tmp_path / "bag", {"/arm1": 0.1, "/arm2": 0.2}, events)
    with pytest.raises(BagError, match=r"2 namespaces, /arm1, /arm2: say which one to read \(namespace="):
        read_recording(path)
    for namespace, q0, law in (("/arm1", 0.1, "im_ic"), ("arm2", 0.2, "pb_ic")):
        rec = read_recording(path, namespace=namespace)
        assert rec.namespace == validated_namespace(namespace) and rec.q[0, 0] == q0
        assert rec.parameters["/imcic_controller"]["law"] == law
    with pytest.raises(BagError, match="has no /joint_states"):
        read_recording(path, namespace="")


def test_imcic_analyze_asks_for_the_namespace_and_passes_it_on(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import imcic_ros.bags.analyze as analyze
    from imcic_ros.cli import main

    path = _bag(tmp_path / "bag", {"/arm1": 0.1, "/arm2": 0.2}, {"/arm2/imcic_controller": {"law": "pb_ic"}})
    assert main(["analyze", str(path)]) == 2
    assert "imcic analyze --namespace" in capsys.readouterr().err
    asked: list[Any] = []

    def analyze_bag(bag: Any, contact_threshold: Any = None, namespace: Any = None) -> list[Any]:
        asked.append(namespace)
        return []

    monkeypatch.setattr(analyze, "analyze_bag", analyze_bag)
    assert main(["analyze", str(path), "--namespace", "/arm2", "--json"]) == 0
    assert main(["analyze", str(path), "--json"]) == 0
    assert asked == ["/arm2", None]


def test_a_replay_generates_the_clock_of_the_bags_namespace(tmp_path: Path) -> None:
    from rosbags.rosbag2 import Reader

    from imcic_ros.bags.replay_plan import plan_replay
    from imcic_ros.nodes.replay_node import message_type

    path = _bag(tmp_path / "bag", {"/arm2": 0.2}, {})
    with Reader(path) as reader:
        plan = plan_replay(path, reader, 0.0, None, True, message_type)
    assert plan.synth_clock and plan.clock_topic == "/arm2/clock"
    assert {topic for topic, _ in plan.msg_types} == {*run_topics("/arm2"), PARAMETER_EVENTS}


# ---- nodes under a namespace ---------------------------------------------------------------
@ros
def test_a_node_on_sim_time_in_a_namespace_warns_without_the_clock_remap(ros_env: dict[str, str]) -> None:
    import rclpy
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions

    from imcic_ros.nodes.sim_clock import warn_if_clock_not_followed

    results = {}
    for name, args in (("plain", []), ("remapped", ["-r", "/clock:=/arm2/clock"])):
        context = rclpy.Context()
        rclpy.init(
            args=["x", "--ros-args", *args],
            context=context,
            domain_id=int(ros_env["ROS_DOMAIN_ID"]),
            signal_handler_options=SignalHandlerOptions.NO,
        )
        try:
            node = rclpy.create_node(
                "probe",
                namespace="/arm2",
                context=context,
                parameter_overrides=[Parameter("use_sim_time", value=True)],
                start_parameter_services=False,
                enable_rosout=False,
            )
            results[name] = warn_if_clock_not_followed(node)
            node.destroy_node()
        finally:
            rclpy.try_shutdown(context=context)
    assert results == {"plain": True, "remapped": False}


def _topics(bag: Path) -> dict[str, int]:
    from rosbags.rosbag2 import Reader

    with Reader(bag) as reader:
        return {c.topic: c.msgcount for c in reader.connections}


@ros
def test_two_experiments_in_one_domain_under_two_namespaces_do_not_see_each_other(
    ros_env: dict[str, str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Both runners' own nodes set ROS_LOG_DIR while they start: one value, restored at the end.
    monkeypatch.setenv("ROS_LOG_DIR", str(tmp_path / "ros_log"))
    domain = int(ros_env["ROS_DOMAIN_ID"])
    arms = {
        # Six processes and two loops on two cores: a command may come later than the default
        # 0.1 s, and then the simulator would step with zero torque instead of waiting for it.
        "/arm1": ({"law": "imc_tde"}, {"duration": 1.5, "payload_mass": 0.0, "command_timeout": 10.0}),
        "/arm2": ({"law": "pb_ic"}, {"duration": 1.5, "payload_mass": 6.0, "command_timeout": 10.0}),
    }
    # A change through /arm2/imcic_controller/set_parameters that leaves the behaviour as it is.
    changes = {"/arm1": [], "/arm2": [Change(0.75, "controller", {"state_timeout": 0.5})]}
    with ThreadPoolExecutor(len(arms)) as pool:
        futures = {
            ns: pool.submit(
                run_experiment,
                tmp_path / ns.strip("/"),
                controller=ctl,
                sim=sim,
                changes=changes[ns],
                domain_id=domain,
                progress=False,
                namespace=ns,
            )
            for ns, (ctl, sim) in arms.items()
        }
        results = {ns: f.result() for ns, f in futures.items()}

    finals = {}
    for ns, result in results.items():
        ctl, sim = arms[ns]
        assert result.ok and result.namespace == ns and result.domain_id == domain
        for cmd in result.commands.values():
            assert cmd[-4:] == ["-r", f"__ns:={ns}", "-r", f"/clock:={ns}/clock"], cmd
        # The simulator took every step on a command of its own controller: none foreign or malformed.
        s = result.sim_stats
        assert s["steps"] == 1500 and s["fresh_steps"] == 1500 and s["zero_torque_steps"] == 0, s
        assert s["rejected_commands"] == 0 and s.get("foreign_commands", 0) == 0, s
        assert "root's /clock" not in result.log("controller") + result.log("recorder")

        # The bag holds its own namespace's topics (resolved names) and the global ones, nothing else.
        assert result.bag is not None
        counts = _topics(result.bag)
        assert all(t.startswith(f"{ns}/") for t in set(counts) - GLOBAL_TOPICS), sorted(counts)
        own = [qualified(ns, t) for t in ("clock", "effort_controller/commands", "imcic/impedance_error")]
        for topic in (*run_topics(ns), ground_truth_topic(ns), *own):
            # 1501 states (t = 0 … 1.5 s); the first one again if the controller was slow to answer it.
            assert counts[topic] >= 1501, (topic, counts[topic])

        # Read back as its namespace's run, with its own nodes' parameters ...
        rec = read_recording(result.bag)
        assert rec.namespace == ns
        assert rec.parameters["/imcic_controller"]["law"] == ctl["law"]
        assert rec.parameters["/imcic_sim"]["payload_mass"] == sim["payload_mass"]
        assert [a.change for a in result.applied] == changes[ns]
        assert [(node, changed) for _, node, changed in rec.changes] == [
            ("/imcic_controller", c.params) for c in changes[ns]
        ], "the change of its own controller, not the other's"
        # ... and equal to the in-process runner of its own parameters, bit for bit.
        offline = simulate_run(ctl, sim)
        np.testing.assert_array_equal(rec.q, offline.q)
        np.testing.assert_array_equal(rec.dq, offline.dq)
        np.testing.assert_array_equal(rec.samples.f_ext, offline.samples.f_ext)
        np.testing.assert_array_equal(rec.samples.xd, offline.samples.xd)
        assert s["final_q"] == offline.q[-1].tolist() and s["final_dq"] == offline.dq[-1].tolist()
        finals[ns] = s["final_q"]
    assert finals["/arm1"] != finals["/arm2"], "the two runs must differ for the comparison to mean anything"
    assert not os.environ.get("ROS_LOG_DIR", "").startswith(str(tmp_path / "arm")), "no runner's log dir left behind"


def simulate_run(controller: dict[str, Any], sim: dict[str, Any]) -> Any:
    """The in-process run of the same parameters: t = 0 … 1.5 s, the states that the bag holds."""
    from imcic_ros.sim.simulation import simulate

    return simulate(controller, {k: v for k, v in sim.items() if k != "duration"}, duration=1.501)
