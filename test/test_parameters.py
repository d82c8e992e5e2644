"""The parameter declarations: validation, and config/ in step with them."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from imcic_ros.cli import parameter_file
from imcic_ros.core.parameters import (
    CONTROLLER_NODE,
    CONTROLLER_PARAMS,
    SIM_NODE,
    SIM_PARAMS,
    defaults,
    merge,
    specs,
    validate,
)
from imcic_ros.core.profiles import profile
from imcic_ros.errors import ParameterError

CONFIG = Path(__file__).resolve().parents[1] / "config"


def test_config_scenario_yaml_is_the_declared_defaults() -> None:
    assert (CONFIG / "scenario.yaml").read_text() == parameter_file(), "run `imcic params --write config/scenario.yaml`"


@pytest.mark.parametrize("name", ["paper", "realistic"])
def test_config_profile_files_are_the_declared_profiles(name: str) -> None:
    text = (CONFIG / f"{name}.yaml").read_text()
    assert text == parameter_file(name), f"run `imcic params --profile {name} --write config/{name}.yaml`"
    doc = yaml.safe_load(text)
    for node in (SIM_NODE, CONTROLLER_NODE):  # loadable as it is: every value valid
        merge(node, defaults(node), doc[node]["ros__parameters"])


def test_unknown_profile_lists_the_known_ones() -> None:
    with pytest.raises(ParameterError, match="known: paper, realistic"):
        profile("lab")


def test_every_config_file_is_a_loadable_ros_parameter_file_of_known_parameters() -> None:
    for path in CONFIG.glob("*.yaml"):
        doc = yaml.safe_load(path.read_text())
        for node, body in doc.items():
            table = specs(node)
            for name, value in body["ros__parameters"].items():
                validate(table[name], value)


def test_every_default_satisfies_its_own_declaration() -> None:
    for spec in (*CONTROLLER_PARAMS, *SIM_PARAMS):
        assert validate(spec, spec.default) == spec.default
        assert spec.description and spec.unit


def test_interface_parameter_names_are_declared() -> None:
    ctl = set(defaults(CONTROLLER_NODE))
    assert {
        "law",
        "impedance.mass",
        "impedance.damping",
        "impedance.stiffness",
        "pb_ic.kp",
        "pb_ic.kv",
        "tde.mbar",
        "tde.lpf_cutoff",
        "model.link_masses",
        "effort_limit",
        "state_timeout",
    } <= ctl
    sim = set(defaults(SIM_NODE))
    assert {
        "mode",
        "rate_hz",
        "payload_mass",
        "wall.y",
        "wall.stiffness",
        "wall.damping",
        "friction.coulomb",
        "friction.viscous",
        "command_timeout",
        "duration",
    } <= sim


@pytest.mark.parametrize(
    ("name", "value", "words"),
    [
        ("payload_mass", -1.0, r"payload_mass = -1.0 is out of range: allowed \[0, 100\] kg"),
        ("payload_mass", True, "must be a number"),
        ("mode", "fast", "one of lockstep, realtime"),
        ("integrator.substeps", 2.5, "must be an integer"),
        ("friction.coulomb", [1.0, 2.0, 3.0], "must have 2 values"),
        ("wall.stiffness", float("inf"), "finite"),
    ],
)
def test_bad_values_are_refused_with_the_name_and_the_allowed_range(name: str, value: object, words: str) -> None:
    with pytest.raises(ParameterError, match=words):
        validate(specs(SIM_NODE)[name], value)


def test_integers_are_accepted_where_doubles_are_declared() -> None:
    assert validate(specs(SIM_NODE)["payload_mass"], 6) == 6.0
    assert validate(specs(CONTROLLER_NODE)["impedance.mass"], [20, 20]) == [20.0, 20.0]
