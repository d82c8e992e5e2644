"""The nodes' Fast DDS profile (imcic_ros/nodes/fastdds_profile.xml): chosen unless the user
has a profile of their own, no shared-memory port, and histories as deep as the QoS asks."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from ros_probe import exe

from imcic_ros.interface import SENSOR_QOS
from imcic_ros.nodes.dds import DDS_PROFILE, use_dds_profile

pytestmark = pytest.mark.ros


def test_the_nodes_use_the_project_dds_profile_unless_the_user_chose_one() -> None:
    env: dict[str, str] = {}
    assert use_dds_profile(env) and env["FASTRTPS_DEFAULT_PROFILES_FILE"] == str(DDS_PROFILE)
    assert "<heartbeatPeriod>" in DDS_PROFILE.read_text()
    for variable in ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE"):
        mine = {variable: "/home/me/dds.xml"}
        assert not use_dds_profile(mine) and mine == {variable: "/home/me/dds.xml"}


def _env_with_profile_less(section: str, tag: str, env: dict[str, str], tmp_path: Path) -> dict[str, str]:
    """`env` with Fast DDS pointed at the project's profile less `section` (a regex over the
    file): a control. The section, whose opening element is `tag`, must be gone, and the rest
    of the profile (its heartbeat period) still there."""
    text = re.sub(section, "", DDS_PROFILE.read_text(), flags=re.S)
    assert f"<{tag}" not in text and "<heartbeatPeriod>" in text
    (tmp_path / "profile.xml").write_text(text)
    return {**env, "FASTRTPS_DEFAULT_PROFILES_FILE": str(tmp_path / "profile.xml")}


def _shared_memory_ports(pid: int) -> set[str]:
    """The Fast DDS shared-memory ports process `pid` has mapped: its own and those it writes to."""
    return set(re.findall(r"/dev/shm/(fastrtps_port\d+)", Path(f"/proc/{pid}/maps").read_text()))


@pytest.mark.parametrize("profile", ["project", "without_locator_list"])
def test_the_nodes_exchange_their_data_over_udp_not_a_shared_memory_port(
    profile: str, ros_env: dict[str, str], start_process: Any, tmp_path: Path
) -> None:
    """A reader SIGKILLed while it holds its shared-memory port's lock stops every writer to it
    for Fast DDS's 1 s lock timeout, inside publish() (fastdds_profile.xml): a simulator stuck
    there takes no zero-torque step when its controller is killed. With the project's profile
    the nodes map no such port and still run; without its locator list (the control) they do
    map them."""
    env = dict(ros_env)
    if profile == "without_locator_list":  # the nodes' participant profile is their locator list
        env = _env_with_profile_less(r"\s*<participant .*?</participant>", "participant", env, tmp_path)
    stats = tmp_path / "sim_stats.json"
    ctl = start_process([*exe("controller_node")], env=env, name="controller")
    sim = start_process(
        [
            *exe("sim_node"),
            "--ros-args",
            "-p",
            "duration:=0.5",
            "-p",
            "hold_at_end:=true",
            "-p",
            f"stats_file:={stats}",
        ],
        env=env,
        name="sim",
    )
    deadline = time.monotonic() + 60.0
    while not stats.exists() and sim.poll() is None and time.monotonic() < deadline:
        time.sleep(0.1)
    assert stats.exists(), start_process.log(sim)
    run = json.loads(stats.read_text())
    assert run["steps"] == run["fresh_steps"] == 500, run  # they talked: every step had its command
    ports = {"sim": _shared_memory_ports(sim.pid), "controller": _shared_memory_ports(ctl.pid)}
    if profile == "project":
        assert ports == {"sim": set(), "controller": set()}
    else:
        assert ports["sim"] and ports["controller"], ports


#: One process, a writer and a reader of the nodes' QoS: COUNT messages published while the
#: reader takes none (a recorder or probe that has fallen behind), then everything it can take.
_FALL_BEHIND = """
import json, sys
import rclpy
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import Header
from imcic_ros.nodes.dds import use_dds_profile
from imcic_ros.nodes.qos import QOS

use_dds_profile()
rclpy.init()
writer, reader = rclpy.create_node("behind_writer"), rclpy.create_node("behind_reader")
pub = writer.create_publisher(Header, "/behind", QOS)
got = []
reader.create_subscription(Header, "/behind", got.append, QOS)
executor = SingleThreadedExecutor()
executor.add_node(reader)
while pub.get_subscription_count() < 1:
    executor.spin_once(timeout_sec=0.05)
count, ack_timeout = int(sys.argv[1]), float(sys.argv[2])
for k in range(count):
    msg = Header()
    msg.stamp.sec = k
    pub.publish(msg)
acked = pub.wait_for_all_acked(Duration(seconds=ack_timeout))
while True:
    before = len(got)
    executor.spin_once(timeout_sec=0.5)
    if len(got) == before:
        break
print(json.dumps({"acked": acked, "stamps": [m.stamp.sec for m in got]}))
rclpy.shutdown()
"""


@pytest.mark.parametrize(
    "profile, count",
    [("project", 8_000), ("project", 12_000), ("without_resource_limits", 8_000)],
)
def test_a_reader_behind_by_up_to_its_depth_loses_nothing_and_further_behind_loses_the_oldest(
    profile: str, count: int, ros_env: dict[str, str], tmp_path: Path
) -> None:
    """A reader of the nodes' QoS (keep last 10,000) that has taken nothing while COUNT samples
    were published: with the project's profile it has the newest 10,000 of them, none missing
    (all 8,000; of 12,000 the last 10,000). Without the profile's resource limits (the control)
    Fast DDS caps its history below the depth: the newer samples are refused, never
    acknowledged, and lost."""
    depth = SENSOR_QOS.depth
    env = dict(ros_env)
    if profile == "without_resource_limits":  # Fast DDS's 5,000-sample cap
        env = _env_with_profile_less(r"\s*<topic>\s*<resourceLimitsQos>.*?</topic>", "resourceLimitsQos", env, tmp_path)
    ack_timeout = "30.0" if profile == "project" else "5.0"
    done = subprocess.run(
        [sys.executable, "-c", _FALL_BEHIND, str(count), ack_timeout],
        env=env,
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout.strip().splitlines()[-1])
    stamps = result["stamps"]
    if profile == "project":
        assert result["acked"]
        assert stamps == list(range(max(0, count - depth), count))
    else:
        assert not result["acked"] and len(stamps) < count, (result["acked"], len(stamps))
