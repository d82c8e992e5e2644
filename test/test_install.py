"""The package installs both ways that docs/interface.md promises:

- `pip install .` into a fresh Python 3.11 venv holding ROS 2 Jazzy from PyPI;
- `colcon build` in a workspace, giving the ros2-run layout (lib/imcic_ros/NAME): in
  test_ros2cli.py, on the workspace its `ros2 run` tests use.

Both work on a copy of the source tree, so the work tree gets no build/ or egg-info.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from ros_probe import without_probe_profile

pytestmark = [pytest.mark.install, pytest.mark.timeout(600)]

REPO = Path(__file__).resolve().parents[1]
DEV_VENV = Path(sys.prefix)
PKG = 'imcic_ros'
# Every executable that setup.py declares must install; `imcic` is there from the start.
EXECUTABLES = ['imcic', 'sim_node', 'controller_node', 'recorder_node', 'composed_nodes']


TOP_LEVEL_SKIP = {'.git', '.venv', 'build', 'install', 'log', 'results',
                  '.pytest_cache', '.mypy_cache', '.ruff_cache'}


def copy_source(dst: Path) -> Path:
    def ignore(folder: str, names: list[str]) -> set[str]:
        skip = {n for n in names if n == '__pycache__' or n.endswith('.egg-info')}
        if Path(folder) == REPO:
            skip |= TOP_LEVEL_SKIP & set(names)
        return skip

    shutil.copytree(REPO, dst, symlinks=True, ignore=ignore)
    return dst


def clean_env(**extra: str) -> dict[str, str]:
    """The environment without any trace of the dev venv or a sourced ROS install."""
    env = {k: v for k, v in os.environ.items() if k not in {
        '_ROS_WHEELS_BOOTSTRAP_COMPLETE', 'LD_LIBRARY_PATH', 'PYTHONPATH', 'PYTHONHOME',
        'VIRTUAL_ENV', 'AMENT_PREFIX_PATH', 'COLCON_PREFIX_PATH', 'CMAKE_PREFIX_PATH'}}
    env['PATH'] = os.pathsep.join(
        p for p in env.get('PATH', '').split(os.pathsep)
        if p and Path(p).resolve() != (DEV_VENV / 'bin').resolve())
    without_probe_profile(env)
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', MPLBACKEND='Agg')
    env.update(extra)
    return env


def run(cmd: list[str] | str, cwd: Path, env: dict[str, str],
        timeout: float = 600, shell: bool = False) -> subprocess.CompletedProcess[str]:
    proc = subprocess.run(cmd, cwd=cwd, env=env, timeout=timeout, shell=shell, check=False,
                          executable='/bin/bash' if shell else None,
                          stdin=subprocess.DEVNULL, capture_output=True, text=True)
    assert proc.returncode == 0, (
        f'{cmd} exited {proc.returncode}\n--- stdout\n{proc.stdout[-5000:]}'
        f'\n--- stderr\n{proc.stderr[-5000:]}')
    return proc


def config_files() -> list[str]:
    return sorted(p.name for p in (REPO / 'config').glob('*.yaml'))


def share_files() -> list[str]:
    """The files for a full ROS 2 install, relative to share/imcic_ros: config/*.yaml (the
    profiles and ros2_control.yaml), the URDFs with their licences and the launch files."""
    return [f'config/{name}' for name in config_files()] + sorted(
        str(p.relative_to(REPO)) for p in [*REPO.glob('urdf/*.urdf'), *REPO.glob('urdf/LICENSE.*'),
                                            *REPO.glob('launch/*.launch.py')])


def test_pip_install_into_fresh_venv(tmp_path: Path) -> None:
    src = copy_source(tmp_path / 'src')
    venv = tmp_path / 'venv'
    env = clean_env(AMENT_PREFIX_PATH=str(venv))
    run([sys.executable, '-m', 'venv', str(venv)], tmp_path, env)
    py = venv / 'bin' / 'python'
    # The pinned runtime (ROS wheels included) first: uv takes it from its cache in
    # seconds where pip needs half a minute; pip alone if uv is missing.
    uv = DEV_VENV / 'bin' / 'uv'
    requirements = ['-r', str(src / 'requirements.txt')]
    if uv.exists():
        run([str(uv), 'pip', 'install', '-q', '--python', str(py), *requirements], tmp_path, env)
    else:
        run([str(py), '-m', 'pip', 'install', '-q', '--no-compile', *requirements], tmp_path, env)
    # Then the package the way a user installs it: the venv's own pip, `pip install .`
    # with dependency resolution (install_requires must accept the pins) and build
    # isolation (setuptools from the index, not the dev venv's).
    run([str(py), '-m', 'pip', 'install', '-q', '--no-compile', '.'], src, env)
    run([str(py), '-m', 'pip', 'check'], tmp_path, env)

    share = venv / 'share' / PKG
    assert (share / 'package.xml').is_file()
    assert (venv / 'share/ament_index/resource_index/packages' / PKG).is_file()
    for name in share_files():
        assert (share / name).is_file(), name
    for exe in EXECUTABLES:
        run([str(venv / 'bin' / exe), '--help'], tmp_path, env)

    # Imports come from the new venv, not from the source tree; the ament index finds
    # the package; ROS is importable; test/ and bench/ are not installed.
    probe = (
        'import imcic_ros, sim_node, rclpy, sys\n'
        'from ament_index_python.packages import get_package_share_directory as g\n'
        'print(imcic_ros.__file__); print(sim_node.__file__); print(g("imcic_ros"))\n'
        'print(sys.prefix)\n')
    out = run([str(py), '-c', probe], tmp_path, env).stdout.split()
    site = venv / 'lib' / f'python{sys.version_info.major}.{sys.version_info.minor}'
    assert all(Path(p).is_relative_to(site) for p in out[:2]), out
    assert Path(out[2]) == share
    assert not (site / 'site-packages' / 'test').exists()
    assert not (site / 'site-packages' / 'bench').exists()
