"""The bare rclpy round-trip floor of a lockstep simulator/controller pair, measured beside the
nodes by bench_ros.py (the README's "floor").

Two minimal processes: a "sim" publishes a sensor_msgs/JointState (2 joints, header stamp) and
waits for the answer; a "controller" answers each state with a std_msgs/Float64MultiArray of
2 values; the next state goes out only after the answer to the last one came. Reliable QoS,
depth 10, no time source, parameters or logging beyond rclpy's own: whatever a real pair does on
top only makes it slower. Two set-ups, the ones the nodes could use: `spin_once` (the sim waits
in SingleThreadedExecutor.spin_once, the controller in rclpy.spin) and `events_spin_once` (both
on rclpy's EventsExecutor, always with a timeout: its spin() busy-waits in this rclpy). Other
waits (a MultiThreadedExecutor thread with an Event, a raw wait set) are no faster and some
stall for seconds (README).

The children are started by `measure_floor` with the project's process helpers
(imcic_ros.experiment.processes), on a locked ROS_DOMAIN_ID with localhost discovery, and
stopped by PID even on error; each exits by itself if its parent dies.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import statistics
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

from imcic_ros.experiment import reserved_domain
from imcic_ros.experiment.processes import start, stop
from imcic_ros.nodes.dds import use_dds_profile

if TYPE_CHECKING:
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray

VARIANTS = ("spin_once", "events_spin_once")
CONTROLLERS = ("spin", "events")
WARMUP = 200
DISCOVERY_TIMEOUT_S = 15.0
ROUND_TRIP_TIMEOUT_S = 5.0
STATE_TOPIC = "floor/joint_states"
COMMAND_TOPIC = "floor/command"
RESULT_PREFIX = "RESULT "


def _qos() -> Any:
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


def watch_parent(parent_pid: int) -> None:
    """Start a daemon thread: SIGINT to this process if its parent dies, _exit 3 s later."""

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(0.5)
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(3.0)
        os._exit(1)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


@contextmanager
def _ros_node(name: str) -> Iterator[Node]:
    """rclpy initialised on $ROS_DOMAIN_ID with one node; shut down on exit."""
    import rclpy

    rclpy.init(domain_id=int(os.environ["ROS_DOMAIN_ID"]))
    node = rclpy.create_node(name)
    try:
        yield node
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def run_controller(executor: str = "spin") -> None:
    """Answer every JointState on STATE_TOPIC with τ = −(q + q̇) on COMMAND_TOPIC until SIGINT/SIGTERM.

    executor: "spin" is rclpy.spin (SingleThreadedExecutor), "events" the experimental EventsExecutor.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.experimental import EventsExecutor
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    try:
        with _ros_node("floor_controller") as node:
            pub = node.create_publisher(Float64MultiArray, COMMAND_TOPIC, _qos())

            def on_state(msg: JointState) -> None:
                out = Float64MultiArray()
                out.data = [-(q + dq) for q, dq in zip(msg.position, msg.velocity)]
                pub.publish(out)

            node.create_subscription(JointState, STATE_TOPIC, on_state, _qos())
            if executor == "events":
                events = EventsExecutor()
                events.add_node(node)
                while node.context.ok():
                    events.spin_once(timeout_sec=1.0)
            else:
                rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass  # SIGINT raises KeyboardInterrupt; SIGTERM shuts the context down: ExternalShutdownException


class _Sim:
    """The sim end: publishes JointStates, waits for answers the way `variant` says."""

    def __init__(self, node: Node, variant: str) -> None:
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray

        self.node = node
        self.variant = variant
        self._state_type = JointState
        self._clock = node.get_clock()
        self.pub = node.create_publisher(JointState, STATE_TOPIC, _qos())
        self.sub = node.create_subscription(Float64MultiArray, COMMAND_TOPIC, self._on_answer, _qos())
        self._expect = -1
        self._answered = -1
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.experimental import EventsExecutor

        self.executor: Any = SingleThreadedExecutor() if variant == "spin_once" else EventsExecutor()
        self.executor.add_node(node)

    def _on_answer(self, msg: Float64MultiArray) -> None:
        seq = round(-msg.data[0])
        self._answered = seq

    def publish(self, seq: int) -> None:
        """Publish the state of step `seq` (q₀ = seq, q̇₀ = 0)."""
        msg = self._state_type()
        msg.header.stamp = self._clock.now().to_msg()
        msg.name = ["joint1", "joint2"]
        msg.position = [float(seq), 0.5]
        msg.velocity = [0.0, 0.1]
        msg.effort = [0.0, 0.0]
        self._expect = seq
        self.pub.publish(msg)

    def round_trip(self, seq: int, timeout: float) -> bool:
        """Publish step `seq` and wait up to `timeout` s for its answer; True if it came."""
        self.publish(seq)
        return self._wait_spin_once(seq, time.monotonic() + timeout)

    def _wait_spin_once(self, seq: int, deadline: float) -> bool:
        while self._answered != seq:
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            self.executor.spin_once(timeout_sec=left)
        return True

    def discover(self, seq: int, timeout: float) -> int:
        """Probe with steps seq, seq+1, ... until one is answered; return the next step."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.pub.get_subscription_count() and self.sub.get_publisher_count():
                ok = self.round_trip(seq, min(0.25, max(0.0, deadline - time.monotonic())))
                seq += 1
                if ok:
                    return seq
            else:
                time.sleep(0.01)
        raise TimeoutError(f"no answer from the controller within {timeout:.0f} s (discovery)")

    def shutdown(self) -> None:
        self.executor.shutdown(timeout_sec=2.0)


def percentile(sorted_values: list[int], p: float) -> float:
    """Nearest-rank percentile (0 < p <= 100) of an ascending list."""
    return float(sorted_values[max(0, math.ceil(p / 100 * len(sorted_values)) - 1)])


def run_sim(variant: str, n: int, warmup: int = WARMUP) -> dict[str, Any]:
    """Discover, run `warmup` then `n` timed lockstep round trips; return the figures."""
    from rclpy.executors import ExternalShutdownException

    try:
        with _ros_node("floor_sim") as node:
            sim = _Sim(node, variant)
            try:
                t0 = time.monotonic()
                seq = sim.discover(1, DISCOVERY_TIMEOUT_S)
                discovery_s = time.monotonic() - t0
                for _ in range(warmup):
                    if not sim.round_trip(seq, ROUND_TRIP_TIMEOUT_S):
                        raise TimeoutError(f"warm-up step {seq}: no answer within {ROUND_TRIP_TIMEOUT_S} s")
                    seq += 1
                lat_ns = [0] * n
                clock = time.perf_counter_ns
                cpu0 = time.process_time()
                start = clock()
                for i in range(n):
                    t = clock()
                    if not sim.round_trip(seq, ROUND_TRIP_TIMEOUT_S):
                        raise TimeoutError(f"step {seq}: no answer within {ROUND_TRIP_TIMEOUT_S} s")
                    lat_ns[i] = clock() - t
                    seq += 1
                total_s = (clock() - start) / 1e9
                cpu_s = time.process_time() - cpu0
            finally:
                sim.shutdown()
    except (KeyboardInterrupt, ExternalShutdownException) as exc:
        raise SystemExit(f"interrupted: {exc!r}") from None
    lat_ns.sort()
    return {
        "round_trips_per_s": n / total_s,
        "p50_us": percentile(lat_ns, 50) / 1e3,
        "p99_us": percentile(lat_ns, 99) / 1e3,
        "variant": variant,
        "n": n,
        "mean_us": statistics.fmean(lat_ns) / 1e3,
        "max_us": lat_ns[-1] / 1e3,
        "discovery_s": discovery_s,
        "sim_cpu_us": cpu_s / n * 1e6,
    }


def measure_floor(
    n: int = 5000, domain_id: int | None = None, *, variant: str = "spin_once", controller: str = "spin"
) -> dict[str, Any]:
    """One controller process (`controller`) and one sim process (`variant`); the sim's figures:
    round_trips_per_s, p50_us, p99_us, mean_us, max_us, discovery_s, sim_cpu_us, variant,
    controller, n, domain_id. Raises RuntimeError with the children's output if the sim fails."""
    if variant not in VARIANTS or controller not in CONTROLLERS:
        raise ValueError(f"variant must be one of {VARIANTS} and controller one of {CONTROLLERS}")
    script = str(Path(__file__).resolve())
    with tempfile.TemporaryDirectory(prefix="floor-") as tmp, reserved_domain(domain_id) as domain:
        env = child_env(domain, Path(tmp))
        child = [sys.executable, script, "--parent-pid", str(os.getpid())]
        result = run_pair(
            [*child, "--role", "controller", "--controller", controller],
            [*child, "--role", "sim", "--variant", variant, "--n", str(n)],
            env, Path(tmp), DISCOVERY_TIMEOUT_S + 30.0 + n * 0.05, f"sim ({variant})",
        )
    result.update(controller=controller, domain_id=domain)
    return result


def child_env(domain: int, folder: Path) -> dict[str, str]:
    """The environment of a floor's children: this one on ROS domain `domain` with localhost
    discovery, the ROS logs in `folder`, unbuffered output (their RESULT line), and the nodes'
    Fast DDS profile (unless the user chose one, as for the nodes): a floor is what two rclpy
    processes do under the middleware settings the nodes run with (their data over UDP, not
    shared memory, costs the bare pair ~15 % of its round trips here)."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    use_dds_profile(env)
    env.pop("ROS_LOCALHOST_ONLY", None)
    env.update(ROS_LOG_DIR=str(folder / "ros_log"), PYTHONUNBUFFERED="1")
    env.setdefault("AMENT_PREFIX_PATH", sys.prefix)
    return env


def run_pair(
    controller: list[str], sim: list[str], env: dict[str, str], logs: Path, timeout: float, what: str
) -> dict[str, Any]:
    """Start the `controller` command, then the `sim` command, wait up to `timeout` s for the sim
    to end, and return the JSON of its last RESULT_PREFIX line; both stopped by PID, even on
    error. RuntimeError with both outputs if the sim failed."""
    procs = [start("controller", controller, env, logs)]
    try:
        sim_proc = start("sim", sim, env, logs)
        procs.append(sim_proc)
        deadline = time.monotonic() + timeout
        while sim_proc.popen.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        out = sim_proc.log.read_text(errors="replace")
        lines = [line for line in out.splitlines() if line.startswith(RESULT_PREFIX)]
        if sim_proc.popen.returncode != 0 or not lines:
            raise RuntimeError(f"{what} rc={sim_proc.popen.returncode}\n{out[-3000:]}\n{procs[0].tail()}")
    finally:
        stop(procs)
    return dict(json.loads(lines[-1][len(RESULT_PREFIX) :]))


def main(argv: list[str] | None = None) -> None:
    """The floor table (default), or one child role."""
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--role", choices=("bench", "controller", "sim"), default="bench")
    parser.add_argument("--variant", choices=VARIANTS, default="spin_once")
    parser.add_argument("--controller", choices=CONTROLLERS, default="spin")
    parser.add_argument("--n", type=int, default=5000, help="timed round trips per run (default 5000)")
    parser.add_argument("--parent-pid", type=int, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.role != "bench":
        if args.parent_pid is not None:
            watch_parent(args.parent_pid)
        if args.role == "controller":
            run_controller(args.controller)
        else:
            print(RESULT_PREFIX + json.dumps(run_sim(args.variant, args.n)), flush=True)
        return
    print("| set-up | round trips/s | p50 µs | p99 µs |")
    print("| --- | --- | --- | --- |")
    for variant, controller in (("spin_once", "spin"), ("events_spin_once", "events")):
        r = measure_floor(args.n, variant=variant, controller=controller)
        print(f"| {variant} / {controller} | {r['round_trips_per_s']:.0f} | {r['p50_us']:.0f} | {r['p99_us']:.0f} |")


if __name__ == "__main__":
    main()
