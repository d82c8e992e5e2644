"""Shared fixtures for the imcic_ros tests.

ros_env        an environment dict for ROS 2 child processes with a ROS_DOMAIN_ID of
               its own (reserved by domain_coordinator for the whole test, so that parallel
               tests and parallel test runs on this machine never share a DDS domain),
               LOCALHOST discovery and AMENT_PREFIX_PATH. It also sets ROS_DOMAIN_ID
               in os.environ for the test, so an in-process rclpy node joins the
               same domain. The rest is pytest's own environment, including the
               ROS wheels' LD_LIBRARY_PATH, so children from the same venv start
               without the wheels' re-exec.
ros_node       an rclpy node in its own context on the ros_env domain (in-process).
probe          a ros_probe.Probe on ros_node: records topics, publishes, calls services.
start_process  start(cmd, ...) -> subprocess.Popen, in its own process group, stopped
               at teardown even when the test fails: SIGINT, wait, SIGTERM, wait,
               SIGKILL, sent to the process group (by its id, the child's PID), with the
               project's own process helpers (imcic_ros.experiment.processes).
"""

from __future__ import annotations

import atexit
import os
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pytest

if TYPE_CHECKING:
    from rclpy.node import Node

# Defaults for running plain `pytest` (the Makefile sets the same).
os.environ.setdefault('AMENT_PREFIX_PATH', sys.prefix)
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('MPLBACKEND', 'Agg')

from imcic_ros.cli import take_sigint
from imcic_ros.errors import RunError

# One machine-wide reservation per ROS_DOMAIN_ID (domain_coordinator), shared with `imcic run`
# and the benchmarks, so that parallel tests and runs on this machine never share a DDS domain.
from imcic_ros.experiment import processes, reserved_domain
from imcic_ros.nodes.dds import use_dds_profile

# The test's own nodes (the probe) run with the nodes' Fast DDS profile, as a recorder does:
# its transport, and histories as deep as their QoS (Fast DDS's defaults cap a reader at 5,000
# samples, and a probe on a busy machine falls further behind than that). Set before any
# participant of this process exists; child processes choose the profile themselves.
use_dds_profile(os.environ)


@pytest.fixture
def ros_env(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> Iterator[dict[str, str]]:
    from ros_probe import without_probe_profile

    with reserved_domain(None) as domain:
        monkeypatch.setenv('ROS_DOMAIN_ID', str(domain))
        env = dict(os.environ)
        env.update(
            ROS_DOMAIN_ID=str(domain),
            ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
            AMENT_PREFIX_PATH=os.environ.get('AMENT_PREFIX_PATH') or sys.prefix,
            ROS_LOG_DIR=str(tmp_path / 'ros_log'),
            PYTHONUNBUFFERED='1',
        )
        env.pop('ROS_LOCALHOST_ONLY', None)  # deprecated in Jazzy, conflicts with the range
        yield without_probe_profile(env)


@pytest.fixture
def ros_node(ros_env: dict[str, str]) -> Iterator[Node]:
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=int(ros_env['ROS_DOMAIN_ID']),
               signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('imcic_test_probe', context=context)
    try:
        yield node
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


@pytest.fixture
def probe(ros_node: Node) -> Iterator[Any]:
    from ros_probe import Probe

    p = Probe(ros_node)
    try:
        yield p
    finally:
        p.close()


# Safety net for when teardown cannot run: a SIGTERM to pytest becomes a
# KeyboardInterrupt (pytest then tears fixtures down), and at exit every process
# group that was started and is still alive gets SIGKILL.
_started_pgids: set[int] = set()


def _kill_leftovers() -> None:
    for pgid in _started_pgids:
        try:
            os.killpg(pgid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass


atexit.register(_kill_leftovers)
# pytest started as a background job of a non-interactive shell inherits SIGINT ignored, and so
# would every process a test starts: a user script under test would then ignore the SIGINT a
# test sends it, as it would not from a terminal. The tests run as from a terminal.
take_sigint()
if signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
    signal.signal(signal.SIGTERM, processes.interrupt)


def _stop_steps(grace: float = 5.0, term_grace: float = 3.0) -> tuple[tuple[signal.Signals, float], ...]:
    """SIGINT and `grace` s, SIGTERM and `term_grace` s, then SIGKILL (processes.stop's steps)."""
    return ((signal.SIGINT, grace), (signal.SIGTERM, term_grace), (signal.SIGKILL, 5.0))


class ProcessStarter:
    def __init__(self, tmp_path: Path) -> None:
        self._tmp_path = tmp_path
        self.started: dict[int, processes.Process] = {}

    @property
    def procs(self) -> list[subprocess.Popen[bytes]]:
        return [p.popen for p in self.started.values()]

    def __call__(self, cmd: list[str], env: dict[str, str] | None = None,
                 name: str | None = None) -> subprocess.Popen[bytes]:
        """Start cmd in a new session/process group; stdout+stderr go to <name>.log."""
        name = name or f'{Path(cmd[0]).name}-{len(self.started)}'
        proc = processes.start(name, cmd, os.environ if env is None else env, self._tmp_path)
        _started_pgids.add(proc.popen.pid)
        self.started[proc.popen.pid] = proc
        return proc.popen

    def log(self, proc: subprocess.Popen[bytes]) -> str:
        """What the process has written to stdout/stderr so far (after its command line)."""
        return self.started[proc.pid].log.read_text(errors='replace')

    def stop(self, proc: subprocess.Popen[bytes], grace: float = 5.0, term_grace: float = 3.0) -> int:
        """SIGINT, `grace` s, SIGTERM, `term_grace` s, SIGKILL to the process group until it is gone."""
        processes.stop([self.started[proc.pid]], _stop_steps(grace, term_grace))
        _started_pgids.discard(proc.pid)
        return proc.wait(timeout=5)

    def stop_all(self) -> None:
        """Stop every process still running, all at once (their grace periods overlap: a
        dask scheduler and its workers, or three nodes, take the longest one's time, not the
        sum), then print each one's log tail."""
        try:
            processes.stop(list(self.started.values()), _stop_steps())
        except RunError as err:
            print(f'!!! {err}')
        for proc in reversed(self.procs):
            _started_pgids.discard(proc.pid)
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired as err:
                print(f'!!! pid {proc.pid}: {err}')
            print(f'--- {proc.args!r} pid={proc.pid} rc={proc.returncode} '
                  f'({self.started[proc.pid].log})\n{self.log(proc)[-3000:]}')


@pytest.fixture
def start_process(tmp_path: Path) -> Iterator[ProcessStarter]:
    starter = ProcessStarter(tmp_path)
    try:
        yield starter
    finally:
        starter.stop_all()
