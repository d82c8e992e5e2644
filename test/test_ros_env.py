"""The test fixtures themselves: DDS between processes on a private domain, and
process clean-up."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

import domain_coordinator.impl
import pytest
from conftest import ProcessStarter

from imcic_ros.errors import ParameterError
from imcic_ros.experiment import reserved_domain, user_domain_id

if TYPE_CHECKING:
    from rclpy.node import Node

PUBLISHER = '''
import rclpy
from rclpy.executors import ExternalShutdownException
from std_msgs.msg import String

rclpy.init()
node = rclpy.create_node('fixture_talker')
pub = node.create_publisher(String, 'fixture_chatter', 10)
node.create_timer(0.05, lambda: pub.publish(String(data='hello')))
try:
    rclpy.spin(node)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
'''

SUBSCRIBER = '''
import sys, time
import rclpy
from std_msgs.msg import String

rclpy.init()
node = rclpy.create_node('fixture_listener')
got = []
node.create_subscription(String, 'fixture_chatter', lambda m: got.append(m.data), 10)
deadline = time.monotonic() + 30
while not got and time.monotonic() < deadline:
    rclpy.spin_once(node, timeout_sec=0.1)
print('received', got[:1], flush=True)
sys.exit(0 if got and got[0] == 'hello' else 1)
'''

pytestmark = pytest.mark.ros


def test_domain_id_is_reserved_and_valid(ros_env: dict[str, str]) -> None:
    domain = int(ros_env['ROS_DOMAIN_ID'])
    assert 1 <= domain <= 100
    assert os.environ['ROS_DOMAIN_ID'] == str(domain)
    assert ros_env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    # domain_coordinator holds port 32768 + id while the id is in use: nobody else gets it,
    # and another reservation meanwhile gets another id.
    probe = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    try:
        with pytest.raises(OSError):
            probe.bind(('', domain_coordinator.impl.PORT_BASE + domain))
    finally:
        probe.close()
    with reserved_domain(None) as other:
        assert other != domain


def test_a_domain_given_by_the_user_is_kept(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv('ROS_DOMAIN_ID', '42')
    assert user_domain_id() == 42
    with reserved_domain(user_domain_id()) as domain:
        assert domain == 42
    monkeypatch.setenv('ROS_DOMAIN_ID', 'lab')
    with pytest.raises(ParameterError, match='ROS_DOMAIN_ID'):
        user_domain_id()
    monkeypatch.delenv('ROS_DOMAIN_ID')
    assert user_domain_id() is None


def test_pub_sub_between_two_processes(ros_env: dict[str, str], start_process: ProcessStarter,
                                       tmp_path: Path) -> None:
    (tmp_path / 'pub.py').write_text(PUBLISHER)
    (tmp_path / 'sub.py').write_text(SUBSCRIBER)
    pub = start_process([sys.executable, str(tmp_path / 'pub.py')], env=ros_env, name='pub')
    sub = start_process([sys.executable, str(tmp_path / 'sub.py')], env=ros_env, name='sub')
    assert sub.wait(timeout=40) == 0, start_process.log(sub)
    assert pub.poll() is None, 'publisher died'
    # SIGINT is the normal way to stop a node: it must exit cleanly.
    assert start_process.stop(pub) == 0, start_process.log(pub)


def test_in_process_node_joins_the_domain(ros_env: dict[str, str], ros_node: Node,
                                          start_process: ProcessStarter, tmp_path: Path) -> None:
    import rclpy.executors
    from std_msgs.msg import String

    (tmp_path / 'pub.py').write_text(PUBLISHER)
    start_process([sys.executable, str(tmp_path / 'pub.py')], env=ros_env, name='pub')
    got: list[str] = []

    def on_message(msg: String) -> None:
        got.append(msg.data)

    ros_node.create_subscription(String, 'fixture_chatter', on_message, 10)
    executor = rclpy.executors.SingleThreadedExecutor(context=ros_node.context)
    executor.add_node(ros_node)
    deadline = time.monotonic() + 30
    while not got and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.1)
    executor.shutdown()
    assert got and got[0] == 'hello'


def test_stop_escalates_to_sigkill(start_process: ProcessStarter) -> None:
    # A process group whose leader and child both ignore SIGINT and SIGTERM.
    script = "trap '' INT TERM; sleep 300 & wait; sleep 300"
    proc = start_process(['bash', '-c', script], name='stubborn')
    time.sleep(0.3)
    t0 = time.monotonic()
    rc = start_process.stop(proc, grace=0.5, term_grace=0.5)
    assert rc == -9
    assert time.monotonic() - t0 < 10
    with pytest.raises(ProcessLookupError):
        os.killpg(proc.pid, 0)  # the whole group is gone, the background sleep too
    pgrep = subprocess.run(['pgrep', '-g', str(proc.pid)], capture_output=True, check=False)
    assert pgrep.returncode == 1, pgrep.stdout
