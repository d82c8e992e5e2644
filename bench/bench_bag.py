"""Benchmark: recording and analysing a run.

- records the 20 s scenario through the nodes (sim, controller, recorder, lockstep) and
  compares what the simulator published with what the bag holds (drops);
- analysis throughput: `imcic_ros.bags.reader.read_recording` (decode + pair + kinematics) against plain
  rosbags deserialisation of the same messages, in messages per second (target >= 80 %).
Prints figures; asserts nothing.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from imcic_ros.bags import analyze_bag, read_recording
from imcic_ros.bags.writer import RUN_TOPICS, typestore
from imcic_ros.experiment import reserved_domain
from imcic_ros.experiment.processes import start, stop

BIN = Path(sys.prefix) / "bin"


def record(bag: Path, duration: float) -> dict[str, object]:
    with reserved_domain(None) as domain:
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "start_new_session": True}
        logs = bag.parent
        rec = start("recorder", [str(BIN / "recorder_node"), "--ros-args", "-p", f"output:={bag}"], env, logs)
        ctl = start("controller", [str(BIN / "controller_node")], env, logs)
        stats = bag.parent / "sim.json"
        try:
            subprocess.run(
                [
                    str(BIN / "sim_node"),
                    "--ros-args",
                    "-p",
                    f"duration:={duration}",
                    "-p",
                    "wait_for_subscribers:=2",
                    "-p",
                    f"stats_file:={stats}",
                ],
                env=env,
                check=True,
                timeout=60 + 5 * duration,
                **quiet,
            )
        finally:
            stop([rec, ctl])
        return dict(json.loads(stats.read_text()))


def plain_rosbags(bag: Path) -> tuple[int, float]:
    from rosbags.highlevel import AnyReader

    start = time.perf_counter()
    n = 0
    with AnyReader([bag], default_typestore=typestore()) as reader:
        conns = [c for c in reader.connections if c.topic in RUN_TOPICS]
        for conn, _, raw in reader.messages(connections=conns):
            reader.deserialize(raw, conn.msgtype)
            n += 1
    return n, time.perf_counter() - start


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / "run"
        stats = record(bag, 20.0)
        meta = (bag / "metadata.yaml").read_text()
        states = int(stats["steps"]) + 1
        n_plain, t_plain = min((plain_rosbags(bag) for _ in range(3)), key=lambda r: r[1])
        t_ours = min(_timed(lambda: read_recording(bag)) for _ in range(3))
        t_report = min(_timed(lambda: analyze_bag(bag)) for _ in range(3))
        counts = json.loads(meta.split("imcic.counts: '")[1].split("'\n")[0].replace("\n      ", " "))
    print("## recording the 20 s scenario (lockstep, with recorder)")
    print(f"states published {states}; in the bag: " + ", ".join(f"{k} {v}" for k, v in counts.items()))
    print(
        f"dropped /joint_states: {states - counts.get('/joint_states', 0)}; "
        f"lockstep with the recorder {stats['steps_per_s']:.0f} steps/s"
    )
    print("\n## analysis throughput (run topics: state, wrench, reference)")
    print("| what | s | messages / s |")
    print("| --- | --- | --- |")
    print(f"| plain rosbags deserialisation | {t_plain:.2f} | {n_plain / t_plain:,.0f} |")
    print(
        f"| read_recording (decode, pair, kinematics) | {t_ours:.2f} | {n_plain / t_ours:,.0f} "
        f"({t_plain / t_ours:.0%}) |"
    )
    print(
        f"| analyze_bag (all of it, σ and the report) | {t_report:.2f} | {n_plain / t_report:,.0f} "
        f"({t_plain / t_report:.0%}) |"
    )


def _timed(fn: object) -> float:
    start = time.perf_counter()
    fn()  # type: ignore[operator]
    return time.perf_counter() - start


if __name__ == "__main__":
    main()
