"""imcic_ros.experiment: experiments through the real node processes, as a user's script runs them.

The ROS tests each run a short experiment (1.5 s of sim time) on a domain the runner locks
itself, and check that every process it started is gone afterwards, also after an error.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import textwrap
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from imcic_ros.analysis.report import saturated_count
from imcic_ros.bags import analyze_bag
from imcic_ros.core.profiles import PAPER_CONTROLLER
from imcic_ros.errors import ImcicError, ParameterError
from imcic_ros.experiment import (
    Change,
    ChangeRefusedError,
    ExecutableNotFoundError,
    RunError,
    format_value,
    node_command,
    reserved_domain,
    ros_arguments,
    run_experiment,
    session,
)
from imcic_ros.paper import Experiment, run_in_process

REPO = Path(__file__).resolve().parents[1]
ros = pytest.mark.ros


@pytest.fixture
def started(monkeypatch: pytest.MonkeyPatch) -> Iterator[list[subprocess.Popen[bytes]]]:
    """The processes that run_experiment (its one-run Session) starts (SIGKILLed at teardown
    should one remain)."""
    procs: list[subprocess.Popen[bytes]] = []
    real = session.start

    def start(*args: Any, **kwargs: Any) -> Any:
        p = real(*args, **kwargs)
        procs.append(p.popen)
        return p

    monkeypatch.setattr(session, "start", start)
    yield procs
    for p in procs:
        try:
            os.killpg(p.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


def _group_gone(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return True
    return False


def assert_all_gone(procs: list[subprocess.Popen[bytes]], count: int) -> None:
    assert len(procs) == count, [p.args for p in procs]
    for p in procs:
        assert p.poll() is not None, f"{p.args!r} (pid {p.pid}) still runs"
        assert _group_gone(p.pid), f"the process group of {p.args!r} (pid {p.pid}) still has members"


@pytest.fixture
def nothing_starts(monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(*args: Any, **kwargs: Any) -> Any:
        raise AssertionError("a process was started")

    monkeypatch.setattr(session, "start", refuse)
    monkeypatch.setattr(session, "Monitor", refuse)


# ---- node_command ---------------------------------------------------------------------------
def _executable(path: Path, text: str = "#!/bin/sh\nexit 0\n") -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    path.chmod(0o755)
    return path


# `ros2 run` itself, with the real ros2cli, on a colcon install and on a pip install into a
# ROS environment: test_ros2cli.py.


def test_node_command_is_the_installed_script_without_ros2(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("PATH", str(tmp_path))  # no ros2 anywhere
    monkeypatch.setenv("AMENT_PREFIX_PATH", sys.prefix)  # the pip install: no lib/imcic_ros/ there
    for name in ("sim_node", "controller_node"):
        assert node_command(name) == [str(Path(sys.executable).parent / name)]


def test_node_command_finds_a_colcon_install_through_the_ament_index(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    prefix = tmp_path / "install" / "imcic_ros"
    (prefix / "share" / "ament_index" / "resource_index" / "packages").mkdir(parents=True)
    (prefix / "share" / "ament_index" / "resource_index" / "packages" / "imcic_ros").write_text("")
    exe = _executable(prefix / "lib" / "imcic_ros" / "sim_node")
    monkeypatch.setenv("PATH", str(tmp_path))
    monkeypatch.setenv("AMENT_PREFIX_PATH", f"{prefix}{os.pathsep}{sys.prefix}")
    assert node_command("sim_node") == [str(exe)]


def test_node_command_says_what_it_looked_for(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("PATH", str(tmp_path))
    monkeypatch.setenv("AMENT_PREFIX_PATH", sys.prefix)
    with pytest.raises(ExecutableNotFoundError) as err:
        node_command("no_such_node")
    assert isinstance(err.value, ImcicError)
    text = str(err.value)
    assert str(Path(sys.executable).parent / "no_such_node") in text
    assert str(Path(sys.prefix) / "lib" / "imcic_ros" / "no_such_node") in text


# ---- arguments ------------------------------------------------------------------------------
def test_values_are_formatted_with_their_ros_type() -> None:
    assert format_value(2.0) == "2.0"
    assert format_value(1e-5) == "1.0e-05"
    assert format_value(1.5e5) == "150000.0"
    assert format_value(3) == "3"
    assert format_value(True) == "true"
    assert format_value("pb_ic") == "'pb_ic'"
    assert format_value("it's") == "'it''s'"
    assert format_value("") == "''"
    assert format_value([20, 20.5]) == "[20.0, 20.5]"
    assert format_value([1, 2]) == "[1, 2]"
    assert format_value(["/clock", "/joint_states"]) == "['/clock', '/joint_states']"
    for bad in ([], [1.0, "a"], float("nan"), None):
        with pytest.raises(ParameterError):
            format_value(bad)
    args = ros_arguments({"duration": 1.5}, Path("/p.yaml"))
    assert args == ["--ros-args", "--params-file", "/p.yaml", "-p", "duration:=1.5"], "-p after the file: it wins"


@ros
def test_ros_parses_the_arguments_back_with_the_right_types() -> None:
    import rclpy
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions

    values: dict[str, Any] = {
        "d": 2.0,
        "small": 1e-5,
        "i": 3,
        "b": False,
        "s": "it's 1.0",
        "empty": "",
        "true_text": "true",
        "da": [20.0, 20.5],
        "ia": [1, 2],
        "sa": ["/clock", "x y"],
    }
    with reserved_domain(None) as domain:
        context = rclpy.Context()
        try:
            rclpy.init(
                args=["x", *ros_arguments(values)],
                context=context,
                domain_id=domain,
                signal_handler_options=SignalHandlerOptions.NO,
            )
            node = rclpy.create_node(
                "imcic_args_probe",
                context=context,
                automatically_declare_parameters_from_overrides=True,
                start_parameter_services=False,
                enable_rosout=False,
            )
            got = {name: node.get_parameter(name) for name in values}
            node.destroy_node()
        finally:
            rclpy.try_shutdown(context=context)
    types = {name: p.type_ for name, p in got.items()}
    assert types == {
        "d": Parameter.Type.DOUBLE,
        "small": Parameter.Type.DOUBLE,
        "i": Parameter.Type.INTEGER,
        "b": Parameter.Type.BOOL,
        "s": Parameter.Type.STRING,
        "empty": Parameter.Type.STRING,
        "true_text": Parameter.Type.STRING,
        "da": Parameter.Type.DOUBLE_ARRAY,
        "ia": Parameter.Type.INTEGER_ARRAY,
        "sa": Parameter.Type.STRING_ARRAY,
    }
    assert {n: (p.value if isinstance(p.value, (str, int, float)) else list(p.value)) for n, p in got.items()} == values


# ---- refused before anything starts ---------------------------------------------------------
@pytest.mark.usefixtures("nothing_starts")
@pytest.mark.parametrize("duration", [0.0, -1.0, 0])
def test_a_run_without_end_is_refused_before_anything_starts(tmp_path: Path, duration: float) -> None:
    with pytest.raises(ParameterError, match="duration > 0"):
        run_experiment(tmp_path / "run", sim={"duration": duration})
    assert not (tmp_path / "run").exists()


@pytest.mark.usefixtures("nothing_starts")
def test_a_parameter_file_without_end_is_refused_before_anything_starts(tmp_path: Path) -> None:
    params = tmp_path / "p.yaml"
    params.write_text("imcic_sim:\n  ros__parameters:\n    duration: 0.0\n")
    with pytest.raises(ParameterError, match="duration > 0"):
        run_experiment(tmp_path / "run", params_file=params)
    assert not (tmp_path / "run").exists()


@pytest.mark.usefixtures("nothing_starts")
@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"controller": {"law": "pid"}}, "one of db_ic, pb_ic, im_ic, imc_tde"),
        ({"controller": {"no_such": 1.0}}, "has no parameter 'no_such'"),
        ({"sim": {"stats_file": "x.json"}}, "stats_file is set by the runner itself"),
        ({"sim": {"hold_at_end": True}}, "hold_at_end is set by the runner itself"),
        ({"controller": {"wait_for_subscribers": 2}}, "wait_for_subscribers is set by the runner itself"),
        ({"changes": [Change(1.5, "sim", {"payload_mass": 6.0})]}, "at or after the end"),
        ({"changes": [Change(0.5, "sim", {"wall.stiffness": 1e4})]}, "cannot change while it runs"),
        ({"changes": [Change(0.5, "controller", {"tde.mbar": 9.0})]}, "must be a list of numbers"),
        ({"changes": [Change(0.5, "sim", {"payload_mass": -1.0})]}, "out of range"),
        ({"params_file": Path("/no/such/file.yaml")}, "does not exist"),
        ({"timeout": 0.0}, "timeout must be > 0"),
    ],
)
def test_bad_arguments_are_refused_before_anything_starts(tmp_path: Path, kwargs: Any, message: str) -> None:
    kwargs = {"sim": {"duration": 1.5}, **kwargs}
    if "duration" not in kwargs["sim"]:
        kwargs["sim"] = {**kwargs["sim"], "duration": 1.5}
    with pytest.raises(ParameterError, match=message):
        run_experiment(tmp_path / "run", **kwargs)


@pytest.mark.usefixtures("nothing_starts")
def test_an_existing_bag_is_refused_before_anything_starts(tmp_path: Path) -> None:
    (tmp_path / "run" / "bag").mkdir(parents=True)
    with pytest.raises(ParameterError, match="exists already"):
        run_experiment(tmp_path / "run", sim={"duration": 1.5})


def test_a_change_says_what_is_wrong_with_it() -> None:
    with pytest.raises(ParameterError, match="'controller' or 'sim'"):
        Change(1.0, "arm", {"payload_mass": 1.0})  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="sim time >= 0"):
        Change(-1.0, "sim", {"payload_mass": 1.0})
    with pytest.raises(ParameterError, match="sets no parameter"):
        Change(1.0, "sim", {})


# ---- real runs ------------------------------------------------------------------------------
def _parameter_events(bag: Path) -> list[tuple[float, str, dict[str, Any]]]:
    """(the event's own stamp, node, changed name → value) of each /parameter_events change.

    The stamp is the node's clock: sim time for the controller (use_sim_time), wall time for
    the simulator. The bag's log time is when the recorder took the event, which under load
    can be a good part of a second of sim time later."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    out = []
    with Reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic == "/parameter_events"]
        for conn, _, raw in reader.messages(connections=conns):
            msg: Any = ts.deserialize_cdr(raw, conn.msgtype)
            changed = {
                p.name: p.value.double_value if p.value.type == 3 else p.value.string_value
                for p in msg.changed_parameters
            }
            if changed:
                out.append((msg.stamp.sec + msg.stamp.nanosec * 1e-9, msg.node, changed))
    return out


@ros
def test_a_short_recorded_run_applies_its_changes_and_leaves_no_process(
    tmp_path: Path, started: list[subprocess.Popen[bytes]], capsys: pytest.CaptureFixture[str]
) -> None:
    changes = [Change(0.5, "sim", {"payload_mass": 6}), Change(1.0, "controller", {"law": "pb_ic"})]
    result = run_experiment(tmp_path / "run", sim={"duration": 1.5}, changes=changes, record=True)
    assert_all_gone(started, 3)
    assert result.ok and result.returncodes == {"controller": 0, "recorder": 0, "sim": 0}
    assert result.sim_stats["steps"] == 1500
    assert result.sim_stats["sim_time_s"] == pytest.approx(1.5)
    assert result.bag == tmp_path / "run" / "bag" and (result.bag / "metadata.yaml").is_file()
    assert (tmp_path / "run" / "sim_stats.json").is_file()
    assert {p.name for p in result.log_dir.glob("*.log")} == {"controller.log", "recorder.log", "sim.log"}
    assert "1.50/1.50 s" in capsys.readouterr().err, "the progress bar over sim time"

    # Each change was answered shortly after its time (the sim does not wait for it).
    assert [a.change for a in result.applied] == [
        Change(0.5, "sim", {"payload_mass": 6.0}),
        Change(1.0, "controller", {"law": "pb_ic"}),
    ]
    for a in result.applied:
        assert a.change.t <= a.sim_time < a.change.t + 0.5, a
    # The nodes say so in their logs ...
    assert re.search(r"payload_mass = 6 kg from t = 0\.[5-9]\d\d s", result.log("sim")), result.log("sim")
    assert "law imc_tde -> pb_ic" in result.log("controller")
    # ... and /parameter_events in the bag tells when (beside the recorder's own `output`, which
    # opens the run's bag and closes it, as in every run of a session).
    events = [e for e in _parameter_events(result.bag) if e[1] != "/imcic_recorder"]
    assert [(node, changed) for _, node, changed in events] == [
        ("/imcic_sim", {"payload_mass": 6.0}),
        ("/imcic_controller", {"law": "pb_ic"}),
    ]
    assert 1.0 <= events[1][0] < 1.5, events  # the controller's clock: sim time


@ros
def test_a_bag_reports_the_saturated_steps_that_the_controller_counted(
    tmp_path: Path, started: list[subprocess.Popen[bytes]]
) -> None:
    # At effort_limit 2 N·m PB-IC saturates through much of the first move (from t = 1 s): under
    # the paper's settings (the `paper` profile of the offline run), with no guard to stop it.
    ctl, sim = {**PAPER_CONTROLLER, "law": "pb_ic", "effort_limit": [2.0, 2.0]}, {"duration": 2.0}
    result = run_experiment(tmp_path / "run", controller=ctl, sim=sim, record=True, progress=False)
    assert_all_gone(started, 3)
    assert result.ok and result.bag is not None
    (report,) = analyze_bag(result.bag)
    offline, samples = run_in_process(Experiment("saturating", "laws", ctl, sim))
    assert offline.saturated_steps is not None and offline.saturated_steps > 500
    # The node counts one step more: its answer to the state at t = 2 s, which nothing applies.
    counted = re.search(r"saturated_steps=(\d+) ", result.log("controller"))
    assert counted and int(counted.group(1)) in (offline.saturated_steps, offline.saturated_steps + 1)
    # The bag holds the state at t = 2 s too, whose τ is the last one repeated (reader.py).
    assert report.saturated_steps == offline.saturated_steps + saturated_count(samples.tau[-1:], ctl["effort_limit"])


@ros
def test_the_parameter_file_reaches_both_nodes_and_the_overrides_win(
    tmp_path: Path, started: list[subprocess.Popen[bytes]]
) -> None:
    import yaml

    params = yaml.safe_load((REPO / "config" / "scenario.yaml").read_text())
    params["imcic_sim"]["ros__parameters"].update(mode="realtime", duration=30.0)
    params["imcic_controller"]["ros__parameters"]["law"] = "pb_ic"
    (tmp_path / "p.yaml").write_text(yaml.safe_dump(params))
    result = run_experiment(
        tmp_path / "run",
        sim={"duration": 0.5},
        changes=[Change(0.2, "controller", {"law": "db_ic"})],
        params_file=tmp_path / "p.yaml",
        record=False,
        progress=False,
    )
    assert_all_gone(started, 2)
    # The file's mode and law, but the duration, and the stats_file, hold_at_end and
    # wait_for_subscribers of the runner (a one-run session).
    assert result.sim_stats["mode"] == "realtime" and result.sim_stats["steps"] == 500
    assert result.duration == 0.5
    assert "law pb_ic -> db_ic" in result.log("controller")
    assert result.commands["sim"][-8:] == [
        "-p",
        "duration:=0.5",
        "-p",
        f"stats_file:='{tmp_path / 'run' / 'sim_stats.json'}'",
        "-p",
        "hold_at_end:=true",
        "-p",
        "wait_for_subscribers:=2",
    ]


@ros
def test_a_refused_change_raises_with_the_reason_and_leaves_no_process(
    tmp_path: Path, started: list[subprocess.Popen[bytes]]
) -> None:
    bad = Change(0.3, "controller", {"tde.mbar": [9.0, 9.0]})
    with pytest.raises(ChangeRefusedError) as err:
        run_experiment(tmp_path / "run", sim={"duration": 1.5}, changes=[bad], record=False, progress=False)
    assert_all_gone(started, 2)
    text = str(err.value)
    assert "/imcic_controller refused the change at t = 0.3 s" in text
    assert "tde.mbar = [9.0, 9.0]" in text and "cannot be stable" in text, text
    assert err.value.change == bad and set(err.value.reasons) == {"tde.mbar"}


@ros
def test_a_run_whose_guard_stops_the_law_says_so_and_keeps_the_bag(
    tmp_path: Path, started: list[subprocess.Popen[bytes]]
) -> None:
    """The controller answers no state after its guard's stop: the run's error names the breach
    (from the controller's log), not a recorder that lost messages."""
    with pytest.raises(RunError) as err:
        run_experiment(tmp_path / "run", controller={"safety.max_speed": 0.001}, sim={"duration": 2.0}, progress=False)
    assert_all_gone(started, 3)
    text = str(err.value)
    assert text.startswith("the controller's guard stopped the law during the run (stopped by safety.max_speed"), text
    assert "lost messages" not in text and "/imcic/reference" in text, text
    assert (tmp_path / "run" / "bag" / "metadata.yaml").is_file(), "the bag of the run up to the stop is kept"


@ros
def test_a_node_that_refuses_its_start_up_parameters_fails_the_run_with_its_reason(
    tmp_path: Path, started: list[subprocess.Popen[bytes]]
) -> None:
    with pytest.raises(RunError) as err:
        run_experiment(tmp_path / "run", controller={"tde.mbar": [9.0, 9.0]}, sim={"duration": 1.5}, progress=False)
    assert_all_gone(started, 3)
    text = str(err.value)
    assert "controller exited with code 2" in text and "cannot be stable" in text, text


@ros
def test_a_run_over_its_timeout_is_stopped(tmp_path: Path, started: list[subprocess.Popen[bytes]]) -> None:
    t0 = time.monotonic()
    with pytest.raises(RunError, match="timeout"):
        run_experiment(tmp_path / "run", sim={"duration": 20.0}, record=True, progress=False, timeout=3.0)
    assert time.monotonic() - t0 < 3.0 + 20.0, "SIGINT stops every node within its grace"
    assert_all_gone(started, len(started))
    assert started, "the timeout fell after the start"


INTERRUPTED = textwrap.dedent(
    """
    import sys
    from pathlib import Path
    from imcic_ros.experiment import run_experiment, session

    real = session.start
    def start(*args, **kwargs):
        p = real(*args, **kwargs)
        print("pid", p.popen.pid, flush=True)
        return p
    session.start = start
    run_experiment(Path(sys.argv[1]), sim={"duration": 60.0}, record=True, progress=False)
    """
)


@ros
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupted_script_leaves_no_process(tmp_path: Path, sig: signal.Signals) -> None:
    env = dict(os.environ, PYTHONPATH=str(REPO), PYTHONUNBUFFERED="1")
    script = subprocess.Popen(
        [sys.executable, "-c", INTERRUPTED, str(tmp_path / "run")],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    pids: list[int] = []
    try:
        assert script.stdout is not None
        for line in script.stdout:
            if line.startswith("pid "):
                pids.append(int(line.split()[1]))
            if len(pids) == 3:
                break
        assert len(pids) == 3, "controller, recorder and sim did not all start"
        # The simulator's node is up once it waits for its readers, or it is past that and
        # running (when discovery was quicker than its first look); the run lasts ~50 s.
        sim_log = tmp_path / "run" / "logs" / "sim.log"
        up_by = time.monotonic() + 5.0
        while "waiting for" not in sim_log.read_text() and time.monotonic() < up_by:
            time.sleep(0.2)
        time.sleep(1.5)
        script.send_signal(sig)  # the script alone, as a terminal's Ctrl-C or `kill PID`
        rest, _ = script.communicate(timeout=60.0)
        assert "KeyboardInterrupt" in rest, rest
        for pid in pids:
            assert _group_gone(pid), f"pid {pid} survived the interrupted script"
    finally:
        if script.poll() is None:
            os.killpg(script.pid, signal.SIGKILL)
            script.wait()
        for pid in pids:
            try:
                os.killpg(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass


def test_the_controller_waits_for_the_readers_of_its_answers_that_the_run_starts(tmp_path: Path) -> None:
    """Simulator (commands) + the recorder's readers among its topics + the runner's of the
    reference; a params file that narrows the recorder's topics narrows the count, so that
    the controller never waits for a reader that nobody starts."""
    from imcic_ros.experiment.recording import controller_readers, recorder_topics

    assert controller_readers(recorder_topics(None), follow_clock=True) == 5
    assert controller_readers(recorder_topics(None), follow_clock=False) == 4
    assert controller_readers(None, follow_clock=True) == 2
    narrow = tmp_path / "narrow.yaml"
    narrow.write_text(
        "imcic_recorder:\n  ros__parameters:\n    topics: [joint_states, /ft_sensor/wrench, /imcic/reference]\n"
    )
    assert recorder_topics(narrow) == ["joint_states", "/ft_sensor/wrench", "/imcic/reference"]
    assert controller_readers(recorder_topics(narrow), follow_clock=True) == 3
    other = tmp_path / "other.yaml"
    other.write_text("imcic_sim:\n  ros__parameters:\n    payload_mass: 6.0\n")
    assert controller_readers(recorder_topics(other), follow_clock=False) == 4


def test_a_urdf_arms_values_are_checked_per_joint_and_a_urdf_on_one_node_only_is_refused() -> None:
    """`imcic run --robot` and a parameter file of a URDF arm: arrays take one value per joint or
    task axis (the nodes check the arm); a timed change likewise; one node without the URDF is
    refused before anything starts."""
    from imcic_ros.core.robot.tasks import PANDA, default_urdf_dir
    from imcic_ros.experiment.checks import checked_run, start_values
    from imcic_ros.sim.urdf.task_realtime import nodes_values
    from imcic_ros.sim.urdf.task_run import TaskRunSettings

    ctl, sim = nodes_values(PANDA, default_urdf_dir(), TaskRunSettings(duration=1.0))
    assert len(ctl["effort_limit"]) == 1 and len(ctl["nullspace.posture"]) == 7
    start = start_values(ctl, sim, None)
    assert start.controller_values["nullspace.posture"] == ctl["nullspace.posture"] and start.duration == 1.0
    run = checked_run(start, True, True, Path("/tmp/never") / "run", {}, {},
                      [Change(0.5, "controller", {"impedance.stiffness": [500.0, 400.0, 300.0]})], False, None)
    assert run.schedule[0].params == {"impedance.stiffness": [500.0, 400.0, 300.0]}
    planar = start_values({}, {"duration": 1.0}, None)  # the paper's arm: two task axes
    with pytest.raises(ParameterError, match=r"the change at t = 0\.5 s: impedance\.stiffness"):
        checked_run(planar, True, True, Path("/tmp/never") / "run", {}, {},
                    [Change(0.5, "controller", {"impedance.stiffness": [1.0] * 3})], False, None)
    with pytest.raises(ParameterError, match="only the simulator names a URDF"):
        start_values({}, sim, None)


@ros
def test_imcic_run_robot_panda_runs_its_task_through_the_nodes_with_the_in_process_figures(
    tmp_path: Path, started: list[subprocess.Popen[bytes]], capsys: pytest.CaptureFixture[str]
) -> None:
    import dataclasses
    import json

    from imcic_ros.cli import main
    from imcic_ros.core.robot.tasks import PANDA, default_urdf_dir
    from imcic_ros.sim.urdf.task_run import TaskRunSettings, run_task, task_metrics

    assert main(["run", "--robot", "panda", "--payload", "6", "--duration", "0.5", "--out", str(tmp_path / "run"),
                 "--json", "--quiet"]) == 0
    assert_all_gone(started, 3)
    (report,) = json.loads(capsys.readouterr().out)["runs"]
    expected = task_metrics(run_task(PANDA, default_urdf_dir(), TaskRunSettings(payload_mass=6.0, duration=0.5)),
                            PANDA)
    assert report["kind"] == "urdf" and report["robot"] == "panda" and report["samples"] == 501
    assert report["law"] == "imc_tde" and report["payload_mass"] == 6.0
    # The truth of the run through the nodes is the in-process run's, to the bit.
    def json_of(v: Any) -> Any:  # the report's JSON: lists, NaN (no contact in 0.5 s) as null
        if isinstance(v, (list, tuple)):
            return [json_of(x) for x in v]
        return None if isinstance(v, float) and v != v else v

    want = {name: json_of(v) for name, v in dataclasses.asdict(expected).items()}
    assert report["metrics_true"] == want and want["sigma_rms_free"][2] > 0.0
