"""The gain tuning on a URDF arm (imcic_ros/tuning.py `tune_robot`, `imcic tune --robot`), on a
short run of the Panda's task, in process."""

from __future__ import annotations

import math

import pytest

from imcic_ros.cli import main
from imcic_ros.paper.robots import ROBOT_GAINS, ROBOTS
from imcic_ros.sim.urdf.task_run import TaskRunSettings
from imcic_ros.tuning import robot_score, tune_robot

pytestmark = pytest.mark.process  # the tuning scores its runs in a process pool

DURATION = 1.2  # s: rest, then the approach in free space


@pytest.fixture(scope="module")
def table():  # type: ignore[no-untyped-def]
    return tune_robot("panda", jobs=1, duration=DURATION, fractions=(0.5, 0.95, 1.05),
                      postures=((10.0, 2.0), (50.0, 10.0)))


def test_the_stable_window_bounds_the_tde_gain_and_the_posture_is_tuned_at_its_winner(table) -> None:  # type: ignore[no-untyped-def]
    mbar = table["g·M̄x"]
    js = {c.params["mbar_fraction"]: j for c, j in mbar.rows}
    assert math.isinf(js[1.05])  # beyond the window's top: refused
    assert math.isfinite(js[0.5]) and math.isfinite(js[0.95])
    assert [j for _, j in mbar.rows] == sorted(j for _, j in mbar.rows)  # best first
    best = mbar.best
    assert best is not None and best[1] == min(js.values())
    assert js[0.95] < js[0.5]  # a larger M̄x tracks better, as on the planar arm
    posture = table["posture"]
    assert {(c.params["posture_stiffness"], c.params["posture_damping"]) for c, _ in posture.rows} == {
        (10.0, 2.0), (50.0, 10.0)}
    settings = TaskRunSettings(duration=DURATION, mbar_fraction=best[0].params["mbar_fraction"],
                               posture_stiffness=10.0, posture_damping=2.0)
    assert dict((tuple(c.params.values()), j) for c, j in posture.rows)[(10.0, 2.0)] == robot_score("panda", settings)


def test_the_chosen_gains_are_each_robots() -> None:
    assert set(ROBOT_GAINS) == set(ROBOTS)
    for gains in ROBOT_GAINS.values():
        TaskRunSettings(**gains)  # the names are the settings'


def test_an_unknown_robot_is_named(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["tune", "--robot", "kuka", "--quiet"]) == 2
    assert "'kuka'" in capsys.readouterr().err
