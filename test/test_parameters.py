"""The parameter declarations: validation, config/ in step with them, the laws' own parameters."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml
from task_spring import in_fresh_interpreter

from imcic_ros.cli import parameter_file
from imcic_ros.core.laws import LAWS, DbIc, registry
from imcic_ros.core.parameters import (
    CONTROLLER_NODE,
    CONTROLLER_PARAMS,
    SIM_NODE,
    SIM_PARAMS,
    controller_params,
    defaults,
    merge,
    specs,
    validate,
)
from imcic_ros.core.paramspec import double_array
from imcic_ros.core.profiles import EXPERIMENT_PROFILES, ROS_PARAMETERS, Profile, experiment_profile, profile
from imcic_ros.errors import ParameterError

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "config"


def test_config_scenario_yaml_is_the_declared_defaults() -> None:
    assert (CONFIG / "scenario.yaml").read_text() == parameter_file(), "run `imcic params --write config/scenario.yaml`"


@pytest.mark.parametrize("name", ["paper", "realistic", "driver"])
def test_config_profile_files_are_the_declared_profiles(name: str) -> None:
    text = (CONFIG / f"{name}.yaml").read_text()
    assert text == parameter_file(name), f"run `imcic params --profile {name} --write config/{name}.yaml`"
    doc = yaml.safe_load(text)
    for node in (SIM_NODE, CONTROLLER_NODE):  # loadable as it is: every value valid
        own = {k: v for k, v in doc[node]["ros__parameters"].items() if k not in ROS_PARAMETERS}
        merge(node, defaults(node), own)


def test_the_driver_profile_runs_beside_a_driver_and_is_no_experiment_profile() -> None:
    doc = yaml.safe_load((CONFIG / "driver.yaml").read_text())
    sim, ctl = doc[SIM_NODE]["ros__parameters"], doc[CONTROLLER_NODE]["ros__parameters"]
    assert (sim["mode"], sim["clock"], sim["sensors.effort"]) == ("realtime", "wall", "measured")
    assert sim["joints"] == ctl["joints"] == ["shoulder", "elbow"]
    assert ctl["use_sim_time"] is False and ctl["wrench.pairing"] == "latest" and ctl["effort_feedback"] == "measured"
    first = (ctl["trajectory.x"][0], ctl["trajectory.y"][0])
    start = sim["initial_position"]
    assert math.isclose(math.dist(start, first), 0.2) and start[1] < sim["wall.y"] - 0.1
    assert "driver" not in EXPERIMENT_PROFILES and {"paper", "realistic"} <= set(EXPERIMENT_PROFILES)
    with pytest.raises(ParameterError, match="not a condition of the paper's experiments"):
        experiment_profile("driver")
    with pytest.raises(ParameterError, match="rclpy's own parameters"):
        Profile("lab", "a profile", ros={CONTROLLER_NODE: {"law": "db_ic"}})


def test_unknown_profile_lists_the_known_ones() -> None:
    with pytest.raises(ParameterError, match="known: paper, realistic"):
        profile("lab")


def test_every_config_file_is_a_loadable_ros_parameter_file_of_known_parameters() -> None:
    for path in CONFIG.glob("*.yaml"):
        if path.name == "ros2_control.yaml":  # ros2_control's nodes: test_ros2_control_files.py
            continue
        doc = yaml.safe_load(path.read_text())
        for node, body in doc.items():
            table = specs(node)
            for name, value in body["ros__parameters"].items():
                if name not in ROS_PARAMETERS:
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


def test_controller_parameters_are_the_common_ones_around_every_registered_laws_own() -> None:
    assert CONTROLLER_PARAMS == controller_params(LAWS)
    own = [spec for cls in LAWS.values() for spec in cls.parameters]
    # imc_tde's own (tde.mbar … tde.imc_cutoff) are listed by test_laws.
    tde = [s.name for s in LAWS["imc_tde"].parameters]
    assert [s.name for s in own] == ["pb_ic.kp", "pb_ic.kv", "im_ic.kp", "im_ic.kv", *tde]
    start = [s.name for s in CONTROLLER_PARAMS].index(own[0].name)
    # The law classes' own declaration objects, in registry order, between the common ones.
    assert all(a is b for a, b in zip(CONTROLLER_PARAMS[start : start + len(own)], own, strict=True))
    assert specs(CONTROLLER_NODE)["law"].choices == tuple(LAWS)


class _Spring(DbIc):
    name = "spring"
    parameters = (double_array("spring.k", (1.0, 2.0), "N/m", "a toy gain", 0.0, 10.0, True),)


def test_a_law_added_to_a_registry_adds_its_parameters_and_its_law_choice() -> None:
    law, *rest = controller_params(registry(*LAWS.values(), _Spring))
    after = [s.name for s in CONTROLLER_PARAMS].index(LAWS["imc_tde"].parameters[-1].name) + 1
    assert rest == [*CONTROLLER_PARAMS[1:after], _Spring.parameters[0], *CONTROLLER_PARAMS[after:]]
    assert law.choices == (*LAWS, "spring") and law.default == "imc_tde"
    with pytest.raises(ParameterError, match=r"spring\.k\[0\] = 0\.0 is out of range: allowed 2 values"):
        validate(_Spring.parameters[0], [0.0, 1.0])


#: A fifth law as a user would write it (test/task_spring.py), registered with the one registry
#: line, in a fresh interpreter, before anything reads the registry: nothing else in the project
#: is edited.
FIFTH_LAW = '''
import json

import task_spring

task_spring.register()

from imcic_ros.analysis.plots import law_style
from imcic_ros.cli import build_parser, parameter_file
from imcic_ros.core.controller import ImpedanceController
from imcic_ros.core.parameters import CONTROLLER_NODE, runtime_names, specs
from imcic_ros.errors import ParameterError
from imcic_ros.nodes.ros_parameters import descriptor
from imcic_ros.paper import Experiment, experiments
from imcic_ros.sim.simulation import simulate

d = descriptor(specs(CONTROLLER_NODE)["task_spring.k"])
ctl = ImpedanceController({"law": "task_spring", "task_spring.k": [400.0, 300.0]})
try:
    ctl.set_parameters({"task_spring.k": [-1.0, 1.0]})
    refused = ""
except ParameterError as err:
    refused = str(err)
run = simulate({"law": "task_spring"}, {}, duration=0.2)
print(json.dumps({
    "choices": list(specs(CONTROLLER_NODE)["law"].choices),
    "descriptor": [d.name, d.description, d.additional_constraints, d.read_only],
    "runtime": "task_spring.k" in runtime_names(CONTROLLER_NODE),
    "file": "task_spring.k: [2000.0, 2000.0]" in parameter_file() and "task_spring.k" in parameter_file("realistic"),
    "gains": ctl.law.gains,
    "refused": refused,
    "steps": run.controller.steps,
    "cli": build_parser().parse_args(["run", "--out", "x", "--law", "task_spring"]).law,
    "label": Experiment("t", "laws", {"law": "task_spring"}).title,
    "style": law_style("task_spring"),
    "paper": "task_spring_payload6" in [e.name for e in experiments()],
}))
'''


@pytest.mark.process  # a Python child with the fifth law registered
def test_a_fifth_law_is_one_class_and_one_registry_line_and_its_parameters_follow() -> None:
    out = in_fresh_interpreter(FIFTH_LAW)
    assert out["choices"] == [*LAWS, "task_spring"]
    assert out["descriptor"] == [
        "task_spring.k",
        "task stiffness K [N/m]",
        "allowed: 2 values, each in (0, 1e+06] N/m",
        False,
    ]
    assert out["runtime"] and out["file"] and out["paper"]
    assert out["gains"] == [[400.0, 300.0], [200.0, 200.0]]
    assert "task_spring.k[0] = -1.0 is out of range" in out["refused"]
    assert out["steps"] > 100
    assert out["cli"] == "task_spring" and out["label"] == "task spring"
    assert out["style"] == {"color": "tab:purple", "label": "task spring"}


def test_a_runs_profile_is_named_by_its_world_and_anything_else_is_custom() -> None:
    from imcic_ros.core.profiles import PROFILES, profile_of

    for name, p in PROFILES.items():
        world = p.values(SIM_NODE)
        # What a run studies or how it is carried out does not change its profile.
        assert profile_of({**world, "payload_mass": 6.0, "duration": 3.0, "mode": "realtime"}) == name
    assert profile_of({}) == "paper"  # every parameter at its default: the paper's world
    assert profile_of({"sensors.encoder_resolution": 2**17}) == "custom"
    assert profile_of({**PROFILES["realistic"].sim, "actuator.delay_steps": 2}) == "custom"
