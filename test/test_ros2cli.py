"""The real `ros2` command line against this package, as a ROS 2 user drives it.

`ros2` is the user's where one is on PATH, else the upstream ros2cli (jazzy) from the
`shared/vendor` folder beside the checkout (VENDOR), installed into the test venv once
(`install-ros2cli`); a clone without that folder and without ROS 2 skips these tests and says
why. The package is colcon-built into
a temporary workspace (`source install/setup.bash`, then `ros2 run imcic_ros NAME`), and the
pip-installed package of the test venv stands for a `pip install .` into a ROS environment.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import pytest
from test_install import PKG, clean_env, copy_source, run, share_files

# One xdist worker for the module: its fixtures install ros2cli into the test venv and build a
# workspace, once (`make test` runs the suite in two processes).
pytestmark = [pytest.mark.ros, pytest.mark.install, pytest.mark.timeout(900), pytest.mark.xdist_group("ros2cli")]

REPO = Path(__file__).resolve().parents[1]
DEV_VENV = Path(sys.prefix)
VENDOR = REPO.parent / "shared" / "vendor"
EXECUTABLES = ["composed_nodes", "controller_node", "imcic", "recorder_node", "sim_node"]


@pytest.fixture(scope="module")
def ros2() -> Path:
    """A real `ros2`: the user's, or the vendored ros2cli installed into the test venv."""
    own = DEV_VENV / "bin" / "ros2"
    if own.exists():
        return own
    users = shutil.which("ros2")
    if users:
        return Path(users)
    installer = VENDOR / "install-ros2cli"
    if not installer.exists():
        pytest.skip(f"no `ros2` on PATH and no {installer}: these tests need the real ROS 2 command line")
    run([str(installer), str(DEV_VENV)], REPO, dict(os.environ), timeout=600)
    return own


@pytest.fixture(scope="module")
def workspace(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A colcon workspace with imcic_ros built into install/."""
    ws = tmp_path_factory.mktemp("ws")
    copy_source(ws / "src" / PKG)
    run([str(DEV_VENV / "bin" / "colcon"), "build"], ws, clean_env(AMENT_PREFIX_PATH=str(DEV_VENV)))
    return ws


def test_colcon_build_in_workspace(workspace: Path) -> None:
    """`colcon build` (the `workspace` fixture's, as in a ROS 2 shell: the ROS prefix, here the
    dev venv, on AMENT_PREFIX_PATH) gives the ros2-run layout; sourced, the package is found."""
    ws = workspace
    env = clean_env(AMENT_PREFIX_PATH=str(DEV_VENV))

    prefix = ws / 'install' / PKG
    for exe in EXECUTABLES:
        assert os.access(prefix / 'lib' / PKG / exe, os.X_OK), exe
    assert (prefix / 'share/ament_index/resource_index/packages' / PKG).is_file()
    assert (prefix / 'share' / PKG / 'package.xml').is_file()
    for name in share_files():
        assert (prefix / 'share' / PKG / name).is_file(), name

    # After sourcing: the prefix is on AMENT_PREFIX_PATH, and what `ros2 run imcic_ros
    # NAME` does (find the package prefix, run lib/imcic_ros/NAME) works.
    script = (
        'source install/setup.bash\n'
        'echo "AMENT_PREFIX_PATH=$AMENT_PREFIX_PATH"\n'
        f'pkg_prefix=$("{DEV_VENV}/bin/python" -c "from ament_index_python.packages '
        f'import get_package_prefix as g; print(g(\'{PKG}\'))")\n'
        'echo "PREFIX=$pkg_prefix"\n'
        f'"{DEV_VENV}/bin/python" -c "import imcic_ros; print(\'MODULE=\' + imcic_ros.__file__)"\n'
        + ''.join(f'"$pkg_prefix/lib/{PKG}/{exe}" --help >/dev/null\n' for exe in EXECUTABLES))
    # (colcon's setup.bash does not survive `set -u`)
    out = run(f'set -eo pipefail\n{script}', ws, env, shell=True).stdout
    values = dict(line.split('=', 1) for line in out.splitlines() if '=' in line)
    assert str(prefix) in values['AMENT_PREFIX_PATH'].split(os.pathsep)
    assert Path(values['PREFIX']) == prefix
    assert Path(values['MODULE']).is_relative_to(prefix)


def _shell_env(ros2: Path, ros_env: dict[str, str]) -> dict[str, str]:
    """A ROS 2 user's shell: ros2 on PATH, the ROS prefix on AMENT_PREFIX_PATH, our domain."""
    env = clean_env(AMENT_PREFIX_PATH=str(DEV_VENV))
    env["PATH"] = f"{ros2.parent}{os.pathsep}{env['PATH']}"
    for key in ("ROS_DOMAIN_ID", "ROS_LOG_DIR"):
        env[key] = ros_env[key]
    return env


def _sourced(workspace: Path, command: str) -> list[str]:
    return ["bash", "-c", f"source {workspace}/install/setup.bash && {command}"]


def _ros2(workspace: Path, env: dict[str, str], command: str, timeout: float = 60.0, probe: Any = None) -> str:
    """`ros2 COMMAND` in the sourced workspace; its stdout and stderr. With `probe`, the probe
    spins meanwhile: a probe left unspun for the seconds a CLI call takes lets its reader's
    history overflow, and it loses messages in the middle of a stream."""
    with subprocess.Popen(_sourced(workspace, f"exec ros2 {command}"), env=env, stdout=subprocess.PIPE,
                          stderr=subprocess.STDOUT, text=True, stdin=subprocess.DEVNULL) as proc:
        try:
            if probe is not None and not probe.spin_until(lambda: proc.poll() is not None, timeout):
                raise subprocess.TimeoutExpired(command, timeout)
            out, _ = proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            raise AssertionError(f"`ros2 {command}` did not end within {timeout:g} s") from None
        finally:
            if proc.poll() is None:
                proc.kill()
    return str(out)


def _until(check: Any, timeout: float = 60.0) -> str:
    """Retry `check()` (a CLI call that discovers the graph anew each time) until it returns text."""
    deadline, last = time.monotonic() + timeout, ""
    while time.monotonic() < deadline:
        ok, last = check()
        if ok:
            return str(last)
        time.sleep(0.5)
    raise AssertionError(f"gave up after {timeout:g} s; last answer:\n{last}")


def test_ros2_pkg_executables_lists_every_executable(ros2: Path, workspace: Path, ros_env: dict[str, str]) -> None:
    out = _ros2(workspace, _shell_env(ros2, ros_env), f"pkg executables {PKG}")
    assert sorted(re.findall(rf"^{PKG} (\S+)$", out, re.M)) == EXECUTABLES, out


def test_ros2_run_nodes_params_describe_and_topic_hz(
    ros2: Path, workspace: Path, ros_env: dict[str, str], start_process: Any
) -> None:
    env = _shell_env(ros2, ros_env)
    start_process(_sourced(workspace, "exec ros2 run imcic_ros controller_node"), env=env, name="controller")
    start_process(
        _sourced(workspace, "exec ros2 run imcic_ros sim_node --ros-args -p mode:=realtime -p duration:=0.0"),
        env=env,
        name="sim",
    )

    def nodes() -> tuple[bool, str]:
        out = _ros2(workspace, env, "node list --no-daemon --spin-time 3")
        return "/imcic_controller" in out and "/imcic_sim" in out, out

    _until(nodes)

    def param(cmd: str, expect: str) -> str:
        # --timeout: how long the CLI waits to discover the node (default 1 s: on a loaded
        # machine it then says "Node not found" and a whole new CLI call is needed).
        verb, rest = cmd.split(" ", 1)
        return _until(lambda: (expect in (out := _ros2(workspace, env, f"param {verb} --timeout 10 {rest}")), out))

    def controller_calls() -> None:
        param("get --no-daemon /imcic_controller law", "String value is: imc_tde")
        param("set --no-daemon /imcic_controller law pb_ic", "Set parameter successful")
        # Refused with the reason the person who typed it needs (ros2 param set still exits 0).
        out = param("set --no-daemon /imcic_controller law pid", "Setting parameter failed")
        assert "one of db_ic, pb_ic, im_ic, imc_tde" in out, out
        out = param("set --no-daemon /imcic_controller tde.mbar '[20.0, 20.0]'", "Setting parameter failed")
        assert "must lie in" in out, out
        param("get --no-daemon /imcic_controller law", "String value is: pb_ic")  # set, then unchanged by the refusals

    def sim_calls() -> None:
        # Descriptors: ranges, units, read-only; a read-only parameter is refused.
        out = param("describe --no-daemon /imcic_sim payload_mass mode", "Parameter name: mode")
        payload, mode = out.split("Parameter name: mode")
        assert re.search(r"Min value: 0\.0", payload) and re.search(r"Max value: 100\.0", payload), out
        assert "[kg]" in payload and re.search(r"Read only: [Ff]alse", payload) is None, out
        assert re.search(r"Read only: [Tt]rue", mode) and "lockstep, realtime" in mode, out
        out = param("set --no-daemon /imcic_sim mode lockstep", "Setting parameter failed")
        assert "read-only" in out.lower() or "read only" in out.lower(), out
        param("set --no-daemon /imcic_sim payload_mass 6.0", "Set parameter successful")

    # The two nodes' calls are independent: side by side, as two people at two terminals.
    with ThreadPoolExecutor(max_workers=2) as pool:
        for calls in [pool.submit(controller_calls), pool.submit(sim_calls)]:
            calls.result()
    # The 1 kHz stream, as `ros2 topic hz` sees it (a loose bound: these machines are noisy),
    # once the CLI is up: its start-up and discovery take seconds on a loaded machine, so the
    # rate checked is its third report or a later one, not whatever a fixed time allowed.
    hz = start_process(
        _sourced(workspace, "exec ros2 topic hz /joint_states --window 2000"),
        env={**env, "PYTHONUNBUFFERED": "1"},
        name="hz",
    )

    def reports() -> tuple[bool, str]:
        out = start_process.log(hz)
        return len(re.findall(r"average rate: ", out)) >= 3, out

    out = _until(reports, timeout=90.0)
    rates = [float(r) for r in re.findall(r"average rate: ([0-9.]+)", out)]
    assert 500.0 < rates[-1] < 1500.0, out


def test_ros2_run_imcic_run_records_and_analyses_a_bag(
    ros2: Path, workspace: Path, ros_env: dict[str, str], tmp_path: Path
) -> None:
    env = _shell_env(ros2, ros_env)
    env.pop("ROS_DOMAIN_ID")  # imcic run takes a free domain of its own
    out = tmp_path / "run"
    proc = run(_sourced(workspace, f"ros2 run imcic_ros imcic run --out {out} --duration 1.5 --quiet --json"),
               tmp_path, env, timeout=300)
    assert (out / "bag" / "metadata.yaml").is_file()
    runs = json.loads(proc.stdout)["runs"]
    assert len(runs) == 1 and runs[0]["samples"] >= 1400 and runs[0]["law"] == "imc_tde", proc.stdout
    # In the sourced workspace the runner starts the nodes with `ros2 run` itself.
    assert (out / "logs" / "sim.log").read_text().startswith("$ ros2 run imcic_ros sim_node")


def test_pip_installed_package_in_a_ros_environment_runs_without_ros2_run(
    ros2: Path, ros_env: dict[str, str], tmp_path: Path
) -> None:
    """`pip install .` into an environment where `ros2` is on PATH: the package is in the
    ament index (share/ament_index), but its executables are console scripts, so `ros2 run`
    would find none; `imcic run` must use the scripts."""
    env = _shell_env(ros2, ros_env)
    env.pop("ROS_DOMAIN_ID")
    assert shutil.which("ros2", path=env["PATH"]), "the test needs ros2 on PATH"
    out = tmp_path / "run"
    proc = run([str(DEV_VENV / "bin" / "imcic"), "run", "--out", str(out), "--duration", "2", "--quiet"],
               tmp_path, env, timeout=300)
    assert (out / "bag" / "metadata.yaml").is_file()
    for name in ("sim", "controller", "recorder"):
        first = (out / "logs" / f"{name}.log").read_text().splitlines()[0]
        assert first.startswith(f"$ {DEV_VENV / 'bin'}/"), first
    assert "| imc_tde |" in proc.stdout, proc.stdout


def test_ros2_lifecycle_deactivate_commands_zero_and_activate_again_is_bumpless(
    ros2: Path, workspace: Path, ros_env: dict[str, str], start_process: Any, probe: Any, tmp_path: Path
) -> None:
    """`ros2 lifecycle set /imcic_controller deactivate`: every command is [0, 0] from the next
    period and none other until `activate`; activated again, the law starts from the measured
    state: its first command is within 1 N·m of the zero-torque step's. In lockstep: the
    simulator waits for every answer, so what the law does depends on nothing but the states."""
    from std_msgs.msg import Float64MultiArray

    env = _shell_env(ros2, ros_env)
    commands: list[tuple[int, tuple[float, ...]]] = []  # (the answered state's stamp, ns; τ)
    # Where the first [0, 0] and the first command after that block are, kept as they come: the
    # probe takes one message per spin, and a predicate that scanned the list at each spin would
    # let it fall behind the 1 kHz stream until its reader's history overflows.
    marks: dict[str, int] = {}

    def command(m: Float64MultiArray) -> None:
        sec, _, nsec = m.layout.dim[0].label.rsplit(" ", 1)[-1].partition(".")
        c = tuple(m.data)
        commands.append((int(sec) * 1_000_000_000 + int(nsec), c))
        if "zero" not in marks and c == (0.0, 0.0):
            marks["zero"] = len(commands) - 1
        elif "zero" in marks and "resumed" not in marks and c != (0.0, 0.0):
            marks["resumed"] = len(commands) - 1

    probe.node.create_subscription(Float64MultiArray, "/effort_controller/commands", command, 1_000_000)
    # A slow move in free space, the whole test long: the law always has something to do.
    params = tmp_path / "slow.yaml"
    params.write_text(
        "imcic_controller:\n  ros__parameters:\n"
        "    trajectory.times: [0.0, 600.0]\n    trajectory.x: [0.30, 0.20]\n    trajectory.y: [0.25, 0.32]\n"
    )
    start_process(_sourced(workspace, f"exec ros2 run imcic_ros controller_node --ros-args --params-file {params}"),
                  env=env, name="controller")
    start_process(_sourced(workspace, "exec ros2 run imcic_ros sim_node --ros-args -p duration:=0.0"),
                  env=env, name="sim")
    assert probe.spin_until(lambda: len(commands) > 500, 120.0)

    def lifecycle(verb: str, expect: str) -> None:
        """`ros2 lifecycle VERB`, retried until its answer holds `expect`."""
        def call() -> tuple[bool, str]:
            command, _, transition = verb.partition(" ")
            out = _ros2(workspace, env, f"lifecycle {command} --no-daemon --spin-time 5 /imcic_controller {transition}",
                        120.0, probe=probe)
            return expect in out, out
        _until(call)

    lifecycle("get", "active [3]")
    lifecycle("set deactivate", "Transitioning successful")
    lifecycle("get", "inactive [2]")
    lifecycle("set activate", "Transitioning successful")

    assert probe.spin_until(lambda: "resumed" in marks, 180.0), "no command after the activation"
    first_zero, end = marks["zero"], marks["resumed"]
    assert any(abs(v) > 0.01 for _, c in commands[:first_zero] for v in c), "nothing to stop"
    block = [t for t, _ in commands[first_zero:end]]
    assert len(block) > 100, len(block)
    assert block == sorted(block), "answers out of order"
    # The command after the block answers the state after the block's last: it is the law's
    # first after activation, not one the probe took later.
    assert commands[end][0] - commands[end - 1][0] == 1_000_000, (commands[end - 1], commands[end])
    resumed = commands[end][1]
    assert max(abs(v) for v in resumed) < 1.0, resumed


def test_ros2_topic_echo_shows_both_nodes_diagnostics(
    ros2: Path, workspace: Path, ros_env: dict[str, str], start_process: Any
) -> None:
    env = _shell_env(ros2, ros_env)
    start_process(_sourced(workspace, "exec ros2 run imcic_ros controller_node"), env=env, name="controller")
    start_process(
        _sourced(workspace, "exec ros2 run imcic_ros sim_node --ros-args -p mode:=realtime -p duration:=0.0"),
        env=env,
        name="sim",
    )

    def echo() -> tuple[bool, str]:
        proc = subprocess.run(
            _sourced(workspace, "timeout -s INT 12 ros2 topic echo --no-daemon /diagnostics "
                                "diagnostic_msgs/msg/DiagnosticArray"),
            env=env, capture_output=True, text=True, timeout=60, check=False,
        )
        out = proc.stdout
        return "name: 'imcic_controller: control loop'" in out and "name: 'imcic_sim" in out, out + proc.stderr

    out = _until(echo, timeout=120.0)
    assert "key: paired_share" in out and "key: steps" in out, out
