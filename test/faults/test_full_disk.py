"""The recorder on a full disk (here: a file-size limit of 2 MiB): a clear error and exit
code 2, no traceback, the run goes on without it, and the bag up to that point is readable."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from ros_probe import exe

from imcic_ros.bags import read_recording

pytestmark = pytest.mark.ros


def test_a_recorder_whose_disk_fills_up_stops_with_its_reason_and_leaves_a_readable_bag(
    ros_env: dict[str, str], start_process: Any, tmp_path: Path
) -> None:
    bag = tmp_path / "bag"
    # ulimit -f: writes past 2 MiB (about 2.5 s of the run, several flushes) fail with EFBIG
    # (SIGXFSZ ignored), as they would with ENOSPC on a full disk.
    limited = f"ulimit -f 2048; trap '' XFSZ; exec {' '.join(exe('recorder_node'))} --ros-args -p output:={bag}"
    recorder = start_process(["bash", "-c", limited], env=ros_env, name="recorder")
    start_process(exe("controller_node"), env=ros_env, name="controller")
    sim = start_process(
        [*exe("sim_node"), "--ros-args", "-p", "duration:=8.0", "-p", "wait_for_subscribers:=2"],
        env=ros_env,
        name="sim",
    )
    assert recorder.wait(timeout=120) == 2
    log = start_process.log(recorder)
    assert "cannot write the bag" in log and "recording stopped at t = " in log, log
    assert "Traceback" not in log, log
    assert sim.wait(timeout=120) == 0  # the run goes on without its recorder
    rec = read_recording(bag)
    assert rec.recovered and len(rec.samples.t) > 50, rec.notes
    assert rec.samples.t[-1] < 8.0  # what was written before the disk filled up
