"""Parameter sets off the control path (nodes/parameter_sets.py, the slow part of each check
in nodes/parameter_checks.py's worker process, the node's own check in stages between the
steps), through processes, with both nodes' step marks on (IMCIC_STEP_TRACE): ten impedance
changes through the controller's set_parameters service, each a new value whose stability
check takes 3-8 ms, on the paper's arm beside the simulator's driver profile and on the
Panda's pose task in lockstep.

What a set must not do is hold a command back. For every state the simulator publishes, the
marks give the time until the first command that answers it or a newer state (a state that
comes while the controller is busy waits; one that a newer state supersedes meanwhile waits
for that one's command), and the slices of the sets' work that ran in between: their CPU
time, pro rata of the part of each slice that fell in the wait, is what the sets held that
state back (the machine's pauses stretch a slice's wall time, not the work in it). It stays
under one period for every state. Checked in one executor callback, each of these sets held
the commands for its whole check (20-40 ms on the paper's arm, 7-8 ms on the Panda).

The waits themselves, the worst while a set is answered against the worst in as long a window
with no set a few tens of ms later, are printed and compared too, more loosely: the machine's
own pauses (several ms here, with no set at all) fall in either kind of window, and while a set
is answered its service traffic and the worker's computing share the machine's two CPUs with
both nodes."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from ros_probe import Probe, exe
from std_msgs.msg import Float64MultiArray

from imcic_ros.core.parameters import CONTROLLER_NODE, SIM_NODE
from imcic_ros.core.robot.tasks import PANDA, default_urdf_dir
from imcic_ros.nodes.trace import ENV, load
from imcic_ros.sim.urdf.task_run import TaskRunSettings, set_up_task

pytestmark = [pytest.mark.ros, pytest.mark.serial]  # a 1 kHz wall-clock loop; latencies in ms

DRIVER = Path(__file__).resolve().parents[1] / "config" / "driver.yaml"
PERIOD_MS = 1.0
SETS = 10


def _sets(probe: Probe, stiffness: Any) -> list[tuple[int, int]]:
    """SETS sets of impedance.stiffness (`stiffness(k)`, new values each time: stability
    analyses that no cache holds) through one client, made and matched before them, as a tool
    that stays has (rqt, a script's node: a new client per set, as `ros2 param set` makes,
    costs the controller's DDS participant a discovery, which is not the set). After each, a
    pause as long again and 50 ms: the quiet windows. Returns (sent, answered) of each set,
    monotonic ns."""
    client = probe.node.create_client(SetParameters, "/imcic_controller/set_parameters")
    assert probe.spin_until(client.service_is_ready, 20.0)
    windows = []
    for k in range(SETS):
        sent = time.monotonic_ns()
        future = client.call_async(SetParameters.Request(parameters=[
            Parameter("impedance.stiffness", value=stiffness(k)).to_parameter_msg()]))
        assert probe.spin_until(future.done, 20.0), "the set was not answered"
        answered = time.monotonic_ns()
        result = future.result().results[0]
        assert result.successful, result.reason
        windows.append((sent, answered))
        probe.spin_for(0.05 + 2e-9 * (answered - sent))
    return windows


def _check(folder: Path, windows: list[tuple[int, int]], what: str) -> None:
    """Print the figures of `what` from the nodes' marks in `folder` and assert that no set
    holds a command back a period."""
    controller, sim = load(folder / f"{CONTROLLER_NODE}.npz"), load(folder / f"{SIM_NODE}.npz")
    stamps = sorted(sim["state_out"])
    never = np.iinfo(np.int64).max
    own = np.array([controller["command_out"].get(stamp, never) for stamp in stamps])
    # The first command at or after each state's own: a running minimum from the newest back.
    answered = np.minimum.accumulate(own[::-1])[::-1]
    published = np.array([sim["state_out"][stamp] for stamp in stamps])
    done = answered < never
    published, answered = published[done], answered[done]
    wait = (answered - published) * 1e-6
    held = np.zeros(wait.size)
    begin, end, cpu = controller["set_slice_begin"], controller["set_slice_end"], controller["set_slice_cpu"]
    for key in begin:
        b, e = begin[key], end[key]
        inside = np.clip(np.minimum(answered, e) - np.maximum(published, b), 0, None) / max(e - b, 1)
        held += 1e-6 * cpu[key] * inside

    def worst(a: int, b: int) -> float:
        inside = (published >= a) & (published <= b)
        assert inside.any(), "no state came while a set was answered"
        return float(wait[inside].max())

    quiet = [(b + 50_000_000, 2 * b - a + 50_000_000) for a, b in windows]
    during = np.array([worst(a, b) for a, b in windows])
    outside = np.array([worst(a, b) for a, b in quiet])
    took = np.array([1e-6 * (b - a) for a, b in windows])
    print(f"\n{what}: {SETS} sets answered in {took.min():.1f} / {np.median(took):.1f} / {took.max():.1f} ms "
          f"(min / median / max); {wait.size} states, their wait for a command p50 {np.median(wait):.3f} ms, "
          f"p99 {np.percentile(wait, 99):.3f} ms; held back by the sets' slices: {np.count_nonzero(held)} states, "
          f"at most {held.max():.3f} ms; the longest wait while a set is answered {during.min():.2f} / "
          f"{np.median(during):.2f} / {during.max():.2f} ms, in as long a window with no set {outside.min():.2f} / "
          f"{np.median(outside):.2f} / {outside.max():.2f} ms")
    for phase, name in enumerate(("take", "wait", "check", "apply", "answer")):  # parameter_sets.py's phases
        keys = [k for k in begin if k % 10 == phase]
        assert len(keys) >= (SETS if phase != 1 else 0), (phase, len(keys))
        if keys:
            wall = np.array([end[k] - begin[k] for k in keys]) * 1e-6
            used = np.array([cpu[k] for k in keys]) * 1e-6
            print(f"  slices {name}: {len(keys)}, wall {np.median(wall):.3f} / {wall.max():.3f} ms, "
                  f"CPU {np.median(used):.3f} / {used.max():.3f} ms (median / max)")
    assert np.count_nonzero(held), "no state came while a slice ran: the measure saw nothing"
    assert held.max() < PERIOD_MS, f"a set held a state's command back {held.max():.3f} ms"
    # The waits with the machine's share in them (see the module's text): 0.3-1.3 ms longer while
    # a set is answered here (median of ten), where a check on the control thread added its 5-40 ms.
    assert np.median(during) <= np.median(outside) + 3 * PERIOD_MS, (during, outside)


def test_a_parameter_set_does_not_hold_the_commands_of_the_paper_s_arm_beside_the_driver(
    probe: Probe, ros_env: dict[str, str], start_process: Any, tmp_path: Path
) -> None:
    heard: list[int] = []
    sub = probe.node.create_subscription(Float64MultiArray, "/effort_controller/commands",
                                         lambda m: heard.append(1), 10)
    env = {**ros_env, ENV: str(tmp_path)}
    ctl = start_process([*exe("controller_node"), "--ros-args", "--params-file", str(DRIVER),
                         "-p", "reference.source:=hold"], env=env, name="controller")
    assert probe.spin_until(lambda: sub.get_publisher_count() >= 1, 60.0)
    sim = start_process([*exe("sim_node"), "--ros-args", "--params-file", str(DRIVER)], env=env, name="sim")
    assert probe.spin_until(lambda: len(heard) > 1000, 60.0), "no commands"
    # Both axes new each time: two stability analyses of every law's (2.5 ms each here).
    windows = _sets(probe, lambda k: [400.0 + 37.0 * (k + 1), 400.0 + 41.0 * (k + 1)])
    assert start_process.stop(ctl) == 0 and start_process.stop(sim) == 0
    _check(tmp_path, windows, "paper's arm, driver profile")


def test_a_parameter_set_does_not_hold_the_commands_of_the_panda_s_pose_task(
    probe: Probe, ros_env: dict[str, str], start_process: Any, tmp_path: Path
) -> None:
    # The Panda's pose task in lockstep (each state waits for the command to the one before). A
    # new impedance on six axes: the proposed law's translational and rotational stability
    # ranges, 7-8 ms on the control thread if it computed them there.
    settings = TaskRunSettings(space="pose", duration=8.0)
    # The estimator of the controller's defaults (the observer over one period of delay): its
    # loop is the larger, its stability ranges the slower to find.
    values = {**set_up_task(PANDA, default_urdf_dir(), settings).values, "tde.estimator": "observer"}
    files = {}
    chain = ("robot_description_file", "base_frame", "tool_frame", "locked_joints", "task.space")
    sim = {**{k: values[k] for k in chain}, "duration": settings.duration, "wall.point": list(PANDA.wall_point),
           "wall.normal": list(PANDA.normal), "wait_for_subscribers": 1, "command_timeout": 10.0}
    for node, params in ((CONTROLLER_NODE, values), (SIM_NODE, sim)):
        files[node] = tmp_path / f"{node}.yaml"
        files[node].write_text(yaml.safe_dump({node: {"ros__parameters": params}}))
    heard: list[int] = []
    probe.node.create_subscription(Float64MultiArray, "/effort_controller/commands", lambda m: heard.append(1), 10)
    env = {**ros_env, ENV: str(tmp_path)}
    ctl = start_process([*exe("controller_node"), "--ros-args", "--params-file", str(files[CONTROLLER_NODE])],
                        env=env, name="controller")
    sim = start_process([*exe("sim_node"), "--ros-args", "--params-file", str(files[SIM_NODE])], env=env, name="sim")
    assert probe.spin_until(lambda: len(heard) > 500, 120.0), "no commands"
    base = [float(v) for v in values["impedance.stiffness"]]
    windows = _sets(probe, lambda k: [v * (1.0 + 0.02 * (k + 1)) for v in base])
    assert start_process.stop(ctl) == 0 and start_process.stop(sim) == 0
    _check(tmp_path, windows, "Panda's pose task, lockstep")
