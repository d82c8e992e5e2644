"""Benchmark: the bare rclpy round-trip floor for a lockstep simulator/controller pair.

Two minimal processes on this machine: a "sim" publishes a sensor_msgs/JointState
(2 joints, position/velocity/effort, header stamp) and waits for the answer; a
"controller" answers each state with a std_msgs/Float64MultiArray of 2 values; the
sim sends the next state only after the answer to the last one arrived. Reliable QoS,
depth 10. No ROS time source, parameters or logging beyond what rclpy creates itself:
whatever a real sim/controller pair does on top only makes it slower.

The controller's "law" is τ = −(q + q̇) on a fresh message per answer; the sim writes
its step number into q₀ (q̇₀ = 0), so it recognises the answer to the step it sent and
ignores any other (e.g. a late answer to a discovery probe).

Sim variants (how the sim waits for the answer):

  spin_once         SingleThreadedExecutor.spin_once loop until the callback saw the
                    answer (the way the lockstep sim node is to wait).
  mt_event          MultiThreadedExecutor.spin in a background thread; the callback sets
                    a threading.Event the main thread waits on. It stalls now and then
                    for 0.1 s to over 5 s, so a run may fail ("no answer within 5 s").
  st_event          the same with a SingleThreadedExecutor.
  waitset           no executor: a wait set on the subscription (rclpy's low-level
                    _rclpy.WaitSet, as rclpy.wait_for_message uses it) and take_message.
  events_spin_once  spin_once loop on rclpy.experimental.EventsExecutor.

Controller executors: "spin" is rclpy.spin (SingleThreadedExecutor, the default);
"events" a spin_once(timeout) loop on the experimental EventsExecutor (in this rclpy
7.1.5 build its spin(), and spin_once() without a timeout, busy-loop at 100 % CPU
holding the GIL, and a controller spinning that way answered nothing).

Both processes are started by measure_floor() as subprocesses of this file
(`--role controller`, `--role sim`), each in its own process group, on a ROS_DOMAIN_ID
of their own (locked like test/conftest.py does) with LOCALHOST discovery; they are
stopped by PID (SIGINT, SIGTERM, SIGKILL) even on error, and each exits by itself if
its parent dies. `python bench/rclpy_floor.py` prints the figures (`--help` for the
variants, controllers, N and repetitions); asserts nothing.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

from imcic_ros.experiment import group_alive, reserved_domain

if TYPE_CHECKING:
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray

VARIANTS = ("spin_once", "mt_event", "st_event", "waitset", "events_spin_once")
CONTROLLERS = ("spin", "events")
WARMUP = 200
DISCOVERY_TIMEOUT_S = 15.0
ROUND_TRIP_TIMEOUT_S = 5.0
STATE_TOPIC = "floor/joint_states"
COMMAND_TOPIC = "floor/command"
RESULT_PREFIX = "RESULT "


# --------------------------------------------------------------------------- children


def _qos() -> Any:
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


def _watch_parent(parent_pid: int) -> None:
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
        self._event = threading.Event()
        self._wait: Callable[[int, float], bool]
        self._spinner: threading.Thread | None = None
        if variant in ("spin_once", "events_spin_once"):
            from rclpy.executors import SingleThreadedExecutor
            from rclpy.experimental import EventsExecutor

            self.executor: Any = SingleThreadedExecutor() if variant == "spin_once" else EventsExecutor()
            self.executor.add_node(node)
            self._wait = self._wait_spin_once
        elif variant in ("mt_event", "st_event"):
            from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor

            self.executor = MultiThreadedExecutor() if variant == "mt_event" else SingleThreadedExecutor()
            self.executor.add_node(node)
            self._spinner = threading.Thread(target=self._spin_background, name="spin", daemon=True)
            self._spinner.start()
            self._wait = self._wait_event
        elif variant == "waitset":
            from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
            from rclpy.signals import SignalHandlerGuardCondition

            self.executor = None
            self._sigint_gc = SignalHandlerGuardCondition(context=node.context)
            self._waitset = _rclpy.WaitSet(1, 1, 0, 0, 0, 0, node.context.handle)
            self._wait = self._wait_waitset
        else:
            raise ValueError(f"unknown variant {variant!r}; expected one of {VARIANTS}")

    def _spin_background(self) -> None:
        from rclpy.executors import ExternalShutdownException

        try:
            self.executor.spin()
        except ExternalShutdownException:
            pass

    def _on_answer(self, msg: Float64MultiArray) -> None:
        seq = round(-msg.data[0])
        self._answered = seq
        if seq == self._expect:
            self._event.set()

    def publish(self, seq: int) -> None:
        """Publish the state of step `seq` (q₀ = seq, q̇₀ = 0)."""
        msg = self._state_type()
        msg.header.stamp = self._clock.now().to_msg()
        msg.name = ["joint1", "joint2"]
        msg.position = [float(seq), 0.5]
        msg.velocity = [0.0, 0.1]
        msg.effort = [0.0, 0.0]
        self._expect = seq
        self._event.clear()
        self.pub.publish(msg)

    def round_trip(self, seq: int, timeout: float) -> bool:
        """Publish step `seq` and wait up to `timeout` s for its answer; True if it came."""
        self.publish(seq)
        return self._wait(seq, time.monotonic() + timeout)

    def _wait_spin_once(self, seq: int, deadline: float) -> bool:
        while self._answered != seq:
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            self.executor.spin_once(timeout_sec=left)
        return True

    def _wait_event(self, seq: int, deadline: float) -> bool:
        return self._event.wait(max(0.0, deadline - time.monotonic()))

    def _wait_waitset(self, seq: int, deadline: float) -> bool:
        ws, sub = self._waitset, self.sub
        while True:
            left = deadline - time.monotonic()
            if left <= 0 or not self.node.context.ok():
                return False
            ws.clear_entities()
            with sub.handle, self._sigint_gc.handle:
                ws.add_subscription(sub.handle)
                ws.add_guard_condition(self._sigint_gc.handle)
                ws.wait(int(left * 1e9))
                if sub.handle.pointer not in ws.get_ready_entities("subscription"):
                    continue
                info = sub.handle.take_message(sub.msg_type, sub.raw)
            if info is not None and round(-info[0].data[0]) == seq:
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
        """Stop the executor, if any, and join its thread (a live one aborts the process at exit)."""
        if self.executor is not None:
            self.executor.shutdown(timeout_sec=2.0)
        if self._spinner is not None:
            self._spinner.join(timeout=5.0)


def _percentile(sorted_values: list[int], p: float) -> float:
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
        "p50_us": _percentile(lat_ns, 50) / 1e3,
        "p99_us": _percentile(lat_ns, 99) / 1e3,
        "variant": variant,
        "n": n,
        "mean_us": statistics.fmean(lat_ns) / 1e3,
        "max_us": lat_ns[-1] / 1e3,
        "discovery_s": discovery_s,
        "sim_cpu_us": cpu_s / n * 1e6,
    }


# --------------------------------------------------------------------------- parent


def _stop(proc: subprocess.Popen[bytes]) -> None:
    """SIGINT, then SIGTERM, then SIGKILL to the child's process group (id = its PID) until gone."""
    for sig, grace in ((signal.SIGINT, 5.0), (signal.SIGTERM, 3.0), (signal.SIGKILL, 5.0)):
        if proc.poll() is not None and not group_alive(proc.pid):
            break
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            pass
        deadline = time.monotonic() + grace
        while time.monotonic() < deadline:
            if proc.poll() is not None and not group_alive(proc.pid):
                break
            time.sleep(0.02)
    proc.wait(timeout=5.0)


def measure_floor(
    n: int = 5000, domain_id: int | None = None, *, variant: str = "spin_once", controller: str = "spin"
) -> dict[str, Any]:
    """Run one controller process (`controller`) and one sim process (`variant`); return the sim's figures.

    Keys: round_trips_per_s, p50_us, p99_us, variant, plus controller, n, mean_us,
    max_us, discovery_s, sim_cpu_us (CPU time of the sim process, all threads, per
    timed round trip), domain_id and rmw. Raises RuntimeError (with the children's
    output) if the sim fails; every child is stopped by PID before returning or raising.
    """
    if variant not in VARIANTS:
        raise ValueError(f"unknown variant {variant!r}; expected one of {VARIANTS}")
    if controller not in CONTROLLERS:
        raise ValueError(f"unknown controller {controller!r}; expected one of {CONTROLLERS}")
    script = str(Path(__file__).resolve())
    tmp = Path(tempfile.mkdtemp(prefix="rclpy_floor-"))
    procs: list[subprocess.Popen[bytes]] = []
    logs: dict[str, Path] = {}

    def start(role: str, env: dict[str, str], *args: str) -> subprocess.Popen[bytes]:
        logs[role] = tmp / f"{role}.log"
        with open(logs[role], "wb") as log:
            proc = subprocess.Popen(
                [sys.executable, script, "--role", role, "--parent-pid", str(os.getpid()), *args],
                env=env,
                stdout=log,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                start_new_session=True,
            )
        procs.append(proc)
        return proc

    try:
        with reserved_domain(domain_id) as domain:
            env = dict(os.environ)
            env.pop("ROS_LOCALHOST_ONLY", None)  # deprecated in Jazzy, conflicts with the range
            env.setdefault("AMENT_PREFIX_PATH", sys.prefix)
            env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
            env.update(
                ROS_DOMAIN_ID=str(domain),
                ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
                ROS_LOG_DIR=str(tmp / "ros_log"),
                PYTHONUNBUFFERED="1",
            )
            start("controller", env, "--controller", controller)
            sim = start("sim", env, "--variant", variant, "--n", str(n))
            timeout = DISCOVERY_TIMEOUT_S + 30.0 + n * 0.05  # generous: >= 20 round trips/s
            try:
                sim.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                pass
            out = logs["sim"].read_text(errors="replace")
            lines = [line for line in out.splitlines() if line.startswith(RESULT_PREFIX)]
            if sim.returncode != 0 or not lines:
                raise RuntimeError(
                    f"sim ({variant}) rc={sim.returncode} after <= {timeout:.0f} s\n--- sim:\n{out[-3000:]}\n"
                    f"--- controller:\n{logs['controller'].read_text(errors='replace')[-3000:]}"
                )
            result: dict[str, Any] = json.loads(lines[-1][len(RESULT_PREFIX) :])
            result.update(controller=controller, domain_id=domain, rmw=env["RMW_IMPLEMENTATION"])
            return result
    finally:
        for proc in reversed(procs):
            try:
                _stop(proc)
            except subprocess.TimeoutExpired:
                print(f"rclpy_floor: pid {proc.pid} survived SIGKILL", file=sys.stderr)
        shutil.rmtree(tmp, ignore_errors=True)


# --------------------------------------------------------------------------- main


def _sigterm_to_interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def main(argv: list[str] | None = None) -> None:
    """CLI: the benchmark table (default) or one child role."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--role", choices=("bench", "controller", "sim"), default="bench")
    parser.add_argument(
        "--variant",
        choices=VARIANTS,
        action="append",
        help="sim variant(s) to run (default: all; --role sim: spin_once)",
    )
    parser.add_argument(
        "--controller", choices=CONTROLLERS, action="append", help="controller executor(s) (default: spin)"
    )
    parser.add_argument("--n", type=int, default=5000, help="timed round trips per run (default 5000)")
    parser.add_argument("--reps", type=int, default=3, help="runs per variant (default 3)")
    parser.add_argument("--domain-id", type=int, default=None, help="ROS_DOMAIN_ID (default: a free, locked one)")
    parser.add_argument("--parent-pid", type=int, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)

    if args.role != "bench":
        if args.parent_pid is not None:
            _watch_parent(args.parent_pid)
        if args.role == "controller":
            run_controller((args.controller or ["spin"])[0])
        else:
            result = run_sim((args.variant or ["spin_once"])[0], args.n)
            print(RESULT_PREFIX + json.dumps(result), flush=True)
        return

    if signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
        signal.signal(signal.SIGTERM, _sigterm_to_interrupt)  # so that measure_floor cleans up
    variants = args.variant or list(VARIANTS)
    controllers = args.controller or ["spin"]
    print(
        f"## bare rclpy lockstep round trip, {args.n} round trips after {WARMUP} warm-up, "
        f"{os.environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')}, {os.cpu_count()} CPUs"
    )
    print("| sim variant | controller | run | round trips/s | p50 µs | p99 µs | max µs | sim CPU µs/rt | discovery s |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |", flush=True)
    medians: dict[str, float] = {}
    for controller in controllers:
        for variant in variants:
            rates = []
            for rep in range(1, args.reps + 1):
                row = f"| {variant} | {controller} | {rep} |"
                try:
                    r = measure_floor(args.n, args.domain_id, variant=variant, controller=controller)
                except RuntimeError as exc:  # e.g. a lost wake-up longer than ROUND_TRIP_TIMEOUT_S
                    reason = next((ln for ln in reversed(str(exc).splitlines()) if "Error" in ln), "failed")
                    print(f"{row} failed: {reason} | | | | | |", flush=True)
                    continue
                rates.append(r["round_trips_per_s"])
                print(
                    f"{row} {r['round_trips_per_s']:.0f} | {r['p50_us']:.0f} | {r['p99_us']:.0f} | {r['max_us']:.0f} "
                    f"| {r['sim_cpu_us']:.0f} | {r['discovery_s']:.2f} |",
                    flush=True,
                )
            if rates:
                medians[f"{variant}/{controller}"] = statistics.median(rates)
    if medians:
        best = max(medians, key=lambda v: medians[v])
        print("\nmedian round trips/s: " + ", ".join(f"{v} {m:.0f}" for v, m in medians.items()) + f"; fastest: {best}")


if __name__ == "__main__":
    main()
