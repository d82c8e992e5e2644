"""The `imcic` command line: help, parameters, errors."""

from __future__ import annotations

import pytest
import yaml

from imcic_ros.cli import main


@pytest.mark.parametrize("cmd", [[], ["paper"], ["run"], ["analyze"], ["replay"], ["tune"], ["params"]])
def test_every_command_has_help(cmd: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main([*cmd, "--help"])
    assert exc.value.code == 0
    assert "usage: imcic" in capsys.readouterr().out


def test_params_prints_a_ros_parameter_file_of_both_nodes(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["params"]) == 0
    doc = yaml.safe_load(capsys.readouterr().out)
    assert doc["imcic_controller"]["ros__parameters"]["law"] == "imc_tde"
    assert doc["imcic_sim"]["ros__parameters"]["wall.stiffness"] == 1.5e5


def test_params_markdown_lists_units_and_ranges(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["params", "--markdown"]) == 0
    out = capsys.readouterr().out
    assert "| `payload_mass` | `0.0` | kg | [0, 100] kg |" in out


@pytest.mark.parametrize("bad", ["law=pb_ic", "robot:law=pb_ic", "controller:law"])
def test_run_refuses_a_malformed_assignment(bad: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["run", "--out", "x", "--set", bad])
    assert exc.value.code == 2
    assert "expected controller:NAME=VALUE or sim:NAME=VALUE" in capsys.readouterr().err


def test_run_parses_timed_changes_with_yaml_values() -> None:
    from imcic_ros.cli.runs import timed_assignment

    assert timed_assignment("10:controller:tde.mbar=[2.0, 2.0]") == (10.0, "controller", "tde.mbar", [2.0, 2.0])
    assert timed_assignment("2.5:sim:payload_mass=6") == (2.5, "sim", "payload_mass", 6)


def test_unknown_law_on_the_command_line_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["paper", "--offline", "--laws", "pid"])
    assert exc.value.code == 2
    assert "invalid choice: 'pid'" in capsys.readouterr().err


def test_the_progress_bar_redraws_at_its_own_pace_not_at_every_step(capsys: pytest.CaptureFixture[str]) -> None:
    """A 1,001-frame animation in a fraction of a second: a handful of redraws, not 1,001, and
    the last one says 1001/1001."""
    from imcic_ros.cli.common import progress

    update, close = progress("animate", True, unit="frame")
    for i in range(1, 1002):
        update(i, 1001)
    close()
    err = capsys.readouterr().err
    assert err.count("\r") < 50, err.count("\r")
    assert "1001/1001" in err.rsplit("\r", 1)[-1]
