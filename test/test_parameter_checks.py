"""The slow part of a parameter check, kept and handed between processes (core/memo.py), and
the controller's check worker that computes it (nodes/parameter_checks.py)."""

from __future__ import annotations

import os
import signal
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
import yaml

from imcic_ros.core import memo
from imcic_ros.core.controller import ImpedanceController
from imcic_ros.core.laws.imc_tde_stability import stable_mass_ratios
from imcic_ros.core.laws.tde_estimators import estimator_stable_ratios
from imcic_ros.core.robot.arm_controller import ArmController
from imcic_ros.core.robot.tasks import PANDA, default_urdf_dir
from imcic_ros.errors import UnstableGainError
from imcic_ros.nodes import parameter_checks
from imcic_ros.nodes.parameter_checks import CheckWorker
from imcic_ros.sim.urdf.task_run import TaskRunSettings, set_up_task

pytestmark = pytest.mark.process  # a Python child process (the worker)

#: Long enough for the worker's start (its imports) and first answer on a busy machine, s.
STARTED_S = 60.0
DRIVER = Path(__file__).resolve().parents[1] / "config" / "driver.yaml"


def _driver_controller() -> ImpedanceController:
    values = yaml.safe_load(DRIVER.read_text())["imcic_controller"]["ros__parameters"]
    return ImpedanceController({k: v for k, v in values.items() if k != "use_sim_time"})


@contextmanager
def _calls(function: memo.Memo) -> Iterator[list[tuple]]:
    """The arguments the memo's function is really called with inside the block."""
    seen: list[tuple] = []
    inner = function.function

    def spy(*args):  # type: ignore[no-untyped-def]
        seen.append(args)
        return inner(*args)

    function.function = spy
    try:
        yield seen
    finally:
        function.function = inner


def test_a_memo_keeps_the_last_results_and_computes_each_once() -> None:
    computed: list[int] = []

    @memo.memoized(maxsize=2)
    def square(x: int) -> int:
        computed.append(x)
        return x * x

    assert [square(2), square(2), square(3), square(2)] == [4, 4, 9, 4]
    assert computed == [2, 3]
    square(4)  # 3 is now the least recently used: it goes
    assert len(square) == 2
    square(3)
    assert computed == [2, 3, 4, 3]
    with pytest.raises(TypeError, match="positional"):
        square(x=2)


def test_what_one_process_records_another_absorbs_and_then_does_not_compute() -> None:
    @memo.memoized(maxsize=8)
    def cube(x: float) -> float:
        return x**3

    with memo.recording() as log:
        cube(2.0)
        cube(2.0)  # found kept: not recorded again
    assert log == [(cube.name, (2.0,), 8.0)]
    cube.cache_clear()
    with _calls(cube) as seen:
        assert memo.absorb([*log, ("no.such.function", (1,), 1)]) == 1
        assert cube(2.0) == 8.0 and seen == []


def test_the_worker_does_the_slow_part_and_the_nodes_check_then_computes_none_of_it() -> None:
    core = _driver_controller()
    worker = CheckWorker()
    try:
        with _calls(estimator_stable_ratios) as seen:
            changes = {"impedance.stiffness": [523.0, 617.0]}  # two new axes: two analyses
            assert worker.warm(core.values, changes, STARTED_S) >= 2
            settings = core.check_parameters(changes)
            assert seen == [], "the node's own check computed a stability range the worker had computed"
            # The check is the node's own: the same values give the same settings without a worker.
            estimator_stable_ratios.cache_clear()
            alone = core.check_parameters(changes)
            assert len(seen) == 2
            assert alone.law_config.gains == settings.law_config.gains
            # A set that the check refuses is refused the same way after the worker's part.
            unstable = {"impedance.stiffness": [523.0, 617.0], "tde.mbar": [40.0, 40.0]}
            worker.warm(core.values, unstable, STARTED_S)
            with pytest.raises(UnstableGainError, match=r"tde\.mbar"):
                core.check_parameters(unstable)
    finally:
        pid = worker.pid
        worker.close()
    assert pid is not None and not Path(f"/proc/{pid}").exists(), "close left the worker running"
    assert worker.warm(core.values, {"impedance.stiffness": [1.0, 2.0]}) == 0
    assert worker.news() == "", "a worker closed on purpose is no news"


def test_on_a_urdf_arm_the_worker_does_the_slow_part_on_its_own_core_of_the_arm() -> None:
    # The Panda's pose task (six axes, the proposed law's published estimate): the worker makes
    # its own core of the arm from the node's values, and a new impedance's stability ranges
    # (translational and rotational: two analyses) are then found kept by the node's check.
    values = set_up_task(PANDA, default_urdf_dir(), TaskRunSettings(space="pose", duration=0.01)).values
    core = ArmController(values)
    worker = CheckWorker()
    try:
        stiffness = [float(v) + 17.0 for v in core.values["impedance.stiffness"]]
        with _calls(stable_mass_ratios) as seen:
            assert worker.warm(core.values, {"impedance.stiffness": stiffness}, STARTED_S) >= 2
            settings = core.check_parameters({"impedance.stiffness": stiffness})
            assert seen == [], "the node's own check computed a stability range the worker had computed"
        assert list(settings.values["impedance.stiffness"]) == stiffness
        # Values the node changed on its own (here without the worker) are the worker's too: the
        # next set is checked over them.
        core.set_parameters({"impedance.damping": [float(v) + 3.0 for v in core.values["impedance.damping"]]})
        with _calls(stable_mass_ratios) as seen:
            assert worker.warm(core.values, {"impedance.stiffness": [v + 1.0 for v in stiffness]}, STARTED_S) >= 2
            core.check_parameters({"impedance.stiffness": [v + 1.0 for v in stiffness]})
            assert seen == []
    finally:
        worker.close()


def test_a_late_answer_is_not_waited_for_and_is_taken_with_the_next_request(monkeypatch: pytest.MonkeyPatch) -> None:
    core = _driver_controller()
    worker = CheckWorker()
    try:
        assert worker.warm(core.values, {"impedance.damping": [41.0, 43.0]}, STARTED_S) >= 1  # started
        monkeypatch.setattr(parameter_checks, "ANSWER_TIMEOUT_S", 0.0)
        late = {"impedance.damping": [47.0, 53.0]}
        assert worker.warm(core.values, late) == 0, "waited for the answer"
        # Both answers now: the late one's two analyses and this one's (already kept: none).
        with _calls(estimator_stable_ratios) as seen:
            assert worker.warm(core.values, late, STARTED_S) >= 2
            core.check_parameters(late)
        assert seen == []
        assert not worker.gone
    finally:
        worker.close()


def test_a_worker_that_dies_is_said_once_and_the_check_goes_on_alone() -> None:
    core = _driver_controller()
    worker = CheckWorker()
    try:
        assert worker.warm(core.values, {"impedance.damping": [61.0, 63.0]}, STARTED_S) >= 1
        os.kill(worker.pid, signal.SIGKILL)
        time.sleep(0.2)
        assert worker.warm(core.values, {"impedance.damping": [67.0, 71.0]}) == 0
        news = worker.news()
        assert news, "the worker's death was not reported"
        assert worker.news() == "", "reported twice"
        core.check_parameters({"impedance.damping": [67.0, 71.0]})  # alone, and still checked
    finally:
        worker.close()



def test_submit_does_not_wait_and_steps_are_checked_one_after_the_other() -> None:
    core = _driver_controller()
    worker = CheckWorker()
    try:
        worker.warm(core.values, {}, STARTED_S)  # started: the worker's imports are done
        # Two steps, as a SetParameters request with two parameters is applied: the second is
        # checked over the first (a new damping over the new stiffness), not over the values.
        steps = [{"impedance.stiffness": [531.0, 533.0]}, {"impedance.damping": [37.0, 39.0]}]
        ticket = worker.submit(core.values, steps)
        assert worker.answered < ticket, "submit waited for the answer"
        deadline = time.monotonic() + 30.0
        while worker.answered < ticket and time.monotonic() < deadline:
            worker.collect(0.1)
        assert worker.answered == ticket
        with _calls(estimator_stable_ratios) as seen:
            core.set_parameters(steps[0])
            core.set_parameters(steps[1])
        assert seen == [], "the second step was not checked over the first"
    finally:
        worker.close()


def test_a_prepared_set_is_used_only_for_the_same_changes_over_the_same_settings() -> None:
    core = _driver_controller()
    changes = {"impedance.stiffness": [541.0, 547.0]}
    core.prepare(changes)
    prepared = core.check_parameters(changes)
    assert core.check_parameters(dict(changes)) is prepared
    # Another value, the same value as another type, or settings changed meanwhile: checked again.
    assert core.check_parameters({"impedance.stiffness": [541.0, 548.0]}) is not prepared
    core.set_parameters({"impedance.damping": [41.0, 41.0]})
    again = core.check_parameters(changes)
    assert again is not prepared and list(again.values["impedance.damping"]) == [41.0, 41.0]
    # A refused set is not kept: its check runs again and says why.
    core.prepare({"tde.mbar": [40.0, 40.0]})
    with pytest.raises(UnstableGainError):
        core.check_parameters({"tde.mbar": [40.0, 40.0]})
