"""Benchmark: the controller beside a driver, in figures.

- the safe stop: a stand-in driver (this process, 500 Hz, wall-clock stamps) stops its states N
  times; the delay from its last state to the controller's zero command (min / median / max),
  against `state_timeout`;
- the paired share: a wrench stamped 0.3 ms off the states, `wrench.pairing` latest;
- the approach: the simulator in the driver profile (config/driver.yaml, 0.2 m from the first
  knot, wall clock) and the controller beside it: the first and the largest torque during the
  approach, and how far the tip is from the knot at approach_time + 0.5 s.

Each part runs on a ROS domain of its own. Prints figures; asserts nothing.

    python -m bench.bench_real_arm [--repeats 10]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from imcic_ros.core.arm import ArmModel
from imcic_ros.core.moves import rest_to_rest_time
from imcic_ros.core.parameters import CONTROLLER_NODE, SIM_NODE, defaults
from imcic_ros.experiment import processes, reserved_domain

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.prefix) / "bin"
CTL = defaults(CONTROLLER_NODE)
SIM = defaults(SIM_NODE)
FIRST_KNOT = np.array([CTL["trajectory.x"][0], CTL["trajectory.y"][0]])
DRIVER_ARGS = ["-p", "use_sim_time:=false", "-p", "wrench.pairing:=latest", "-p", "effort_feedback:=measured"]


class Node:
    """An rclpy node of this process on `domain`, spun by hand."""

    def __init__(self, domain: int) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("bench_real_arm", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin_until(self, done: Any, timeout: float) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end and not done():
            self.executor.spin_once(timeout_sec=0.005)
        return bool(done())

    def close(self) -> None:
        import rclpy

        self.executor.remove_node(self.node)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def _env(domain: int, logs: Path) -> dict[str, str]:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               AMENT_PREFIX_PATH=os.environ.get("AMENT_PREFIX_PATH", str(BIN.parent)), ROS_LOG_DIR=str(logs))
    env.pop("ROS_LOCALHOST_ONLY", None)
    return env


def _driver(n: Node, rate_hz: float, offset_ns: int = 0) -> dict[str, Any]:
    """A still arm at the first knot with 8 N on the tip; `state["on"]` starts and stops it."""
    from geometry_msgs.msg import WrenchStamped
    from sensor_msgs.msg import JointState

    from imcic_ros.nodes.qos import QOS

    arm = ArmModel(tuple(CTL["model.link_lengths"]), tuple(CTL["model.link_masses"]), 0.0, 0.0)
    q = [float(v) for v in arm.inverse_kinematics(FIRST_KNOT)]
    js_pub = n.node.create_publisher(JointState, "/joint_states", QOS)
    w_pub = n.node.create_publisher(WrenchStamped, "/ft_sensor/wrench", QOS)
    state: dict[str, Any] = {"on": True, "last": 0.0, "published": 0}

    def tick() -> None:
        if not state["on"]:
            return
        now = time.time_ns()
        js, w = JointState(), WrenchStamped()
        js.header.stamp.sec, js.header.stamp.nanosec = divmod(now, 1_000_000_000)
        w.header.stamp.sec, w.header.stamp.nanosec = divmod(now + offset_ns, 1_000_000_000)
        js.name, js.position, js.velocity = ["joint1", "joint2"], q, [0.0, 0.0]
        w.wrench.force.y = 8.0
        w_pub.publish(w)
        js_pub.publish(js)
        state["last"] = time.monotonic()
        state["published"] += 1

    n.node.create_timer(1.0 / rate_hz, tick)
    return state


def _commands(n: Node) -> list[tuple[float, tuple[float, ...]]]:
    from std_msgs.msg import Float64MultiArray

    store: list[tuple[float, tuple[float, ...]]] = []
    n.node.create_subscription(Float64MultiArray, "/effort_controller/commands",
                               lambda m: store.append((time.monotonic(), tuple(m.data))), 10_000)
    return store


def safe_stop(stops: int, logs: Path) -> tuple[list[float], float]:
    """Delays (s) from the driver's last state to the zero command, and the state_timeout."""
    timeout = float(CTL["state_timeout"])
    with reserved_domain(None) as domain:
        n = Node(domain)
        drv, cmds = _driver(n, 500.0), _commands(n)
        ctl = processes.start("controller", [str(BIN / "controller_node"), "--ros-args", *DRIVER_ARGS,
                                             "-p", "reference.source:=hold"], _env(domain, logs), logs)
        delays = []
        try:
            for _ in range(stops):
                drv["on"] = True
                n.spin_until(lambda: len(cmds) > 200 and cmds[-1][1] != (0.0, 0.0), 60.0)
                drv["on"] = False
                stopped, k = drv["last"], len(cmds)
                n.spin_until(lambda: cmds[-1][1] == (0.0, 0.0), 5.0)
                delays.append(next(t for t, c in cmds[k - 1:] if c == (0.0, 0.0)) - stopped)
                cmds.clear()
        finally:
            processes.stop([ctl])
            n.close()
    return delays, timeout


def paired_share(logs: Path, seconds: float = 5.0) -> tuple[int, int]:
    """(states the controller took, states it commanded) with wrenches 0.3 ms off."""
    with reserved_domain(None) as domain:
        n = Node(domain)
        _driver(n, 500.0, offset_ns=300_000)
        cmds = _commands(n)
        ctl = processes.start("paired", [str(BIN / "controller_node"), "--ros-args", *DRIVER_ARGS,
                                         "-p", "reference.source:=hold"], _env(domain, logs), logs)
        try:
            n.spin_until(lambda: bool(cmds), 120.0)  # the controller is up
            n.spin_until(lambda: False, seconds)
        finally:
            processes.stop([ctl])
            n.close()
    text = ctl.log.read_text()
    if "stats " not in text:
        raise SystemExit(f"the controller logged no stats:\n{text[-2000:]}")
    line = text.split("stats ", 1)[1].splitlines()[0]
    stats = dict(kv.split("=") for kv in line.split())
    return int(stats["states"]), int(stats["steps"])


def approach(logs: Path) -> dict[str, float]:
    """The first and largest |τ| of the approach, N·m, and the tip's distance from the first
    knot at approach_time + 0.5 s, m."""
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    driver = ROOT / "config" / "driver.yaml"
    profile = yaml.safe_load(driver.read_text())
    names = profile["imcic_controller"]["ros__parameters"]["joints"]
    ctl = profile["imcic_controller"]["ros__parameters"]
    # reference.approach_time, or longer where reference.max_speed asks (the profile starts 0.2 m away).
    t_a = rest_to_rest_time(0.2, float(ctl.get("reference.approach_time", CTL["reference.approach_time"])),
                            float(ctl.get("reference.max_speed", CTL["reference.max_speed"])))
    arm = ArmModel(tuple(SIM["arm.link_lengths"]), tuple(SIM["arm.link_masses"]), 0.0, 0.0)
    with reserved_domain(None) as domain:
        n = Node(domain)
        cmds: list[tuple[int, tuple[float, ...]]] = []
        states: list[Any] = []

        def take(m: Float64MultiArray) -> None:
            sec, _, nsec = m.layout.dim[0].label.rsplit(" ", 1)[-1].partition(".")
            cmds.append((int(sec) * 1_000_000_000 + int(nsec), tuple(m.data)))

        sub = n.node.create_subscription(Float64MultiArray, "/effort_controller/commands", take, 100_000)
        n.node.create_subscription(JointState, "/joint_states", states.append, 100_000)
        env = _env(domain, logs)
        args = ["--ros-args", "--params-file", str(driver)]
        # The first command taken here must be the controller's first: it takes no state until
        # both readers of its commands (the simulator's and this node's) are matched on its
        # side, and the simulator starts once this node knows the controller's publisher.
        procs = [processes.start("approach", [str(BIN / "controller_node"), *args, "-p", "wait_for_subscribers:=2"],
                                 env, logs)]
        try:
            n.spin_until(lambda: sub.get_publisher_count() >= 1, 60.0)
            procs.append(processes.start("sim", [str(BIN / "sim_node"), *args], env, logs))
            def done() -> bool:
                if not (cmds and states):
                    return False
                last = states[-1].header.stamp
                return bool(last.sec * 1_000_000_000 + last.nanosec - cmds[0][0] > (t_a + 1.0) * 1e9)

            n.spin_until(done, 120.0)
        finally:
            processes.stop(procs)
            n.close()
    t0 = cmds[0][0]
    during = [max(abs(v) for v in c) for t, c in cmds if t - t0 <= t_a * 1e9]
    due = t0 + (t_a + 0.5) * 1e9
    after = next(m for m in states if m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec >= due)
    i, j = after.name.index(names[0]), after.name.index(names[1])
    tip = np.asarray(arm.forward_kinematics(np.array([after.position[i], after.position[j]])))
    return {"first_nm": max(abs(v) for v in cmds[0][1]), "largest_nm": max(during),
            "distance_mm": 1e3 * float(np.hypot(*(tip - FIRST_KNOT)))}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=10, help="how often the driver's states stop")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="bench-real-arm-") as tmp:
        logs = Path(tmp)
        delays, timeout = safe_stop(args.repeats, logs)
        took, commanded = paired_share(logs)
        a = approach(logs)
    ms = [1e3 * d for d in delays]
    print(f"safe stop: zero torque {min(ms):.1f} / {statistics.median(ms):.1f} / {max(ms):.1f} ms "
          f"(min / median / max of {len(ms)}) after the last state; state_timeout {1e3 * timeout:g} ms")
    print(f"paired share, wrench 0.3 ms off, latest: {commanded} of {took} states commanded "
          f"({100 * commanded / took:.2f} %)")
    print(f"approach from 0.2 m: first command {a['first_nm']:.3f} N·m, largest {a['largest_nm']:.2f} N·m, "
          f"tip {a['distance_mm']:.2f} mm from the first knot at approach_time + 0.5 s")


if __name__ == "__main__":
    main()
