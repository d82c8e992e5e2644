"""Random parameter sets on both nodes: random names, types, lengths and values,
NaN, inf and huge numbers, in sets of one to four. In-process through the very call that the
parameter services make (`set_parameters_atomically`; the service turns a
ParameterNotDeclaredException into a refusal and lets anything else crash the node), so many
examples; a rejected set leaves every parameter as it was, an accepted one leaves every
parameter within its declared range and the node's working copy equal to its parameters (as
their specs read them: one number for a per-joint `effort_limit` is that number for each joint).
A few sets go through the real services of running node processes (test_fuzz_processes.py)."""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from typing import Any

import pytest
from fuzzing import FAST, doubles, in_process
from hypothesis import assume, event, given
from hypothesis import strategies as st
from rclpy.exceptions import ParameterNotDeclaredException
from rclpy.parameter import Parameter

from imcic_ros.core.parameters import CONTROLLER_NODE, SIM_NODE, ParamSpec, runtime_names, specs, validate
from imcic_ros.nodes.ros_parameters import to_python

INT64 = st.integers(-(2**63), 2**63 - 1)


def _near(spec: ParamSpec) -> st.SearchStrategy[Any]:
    """Values of the spec's own kind, at and around its bounds, and its choices."""
    if spec.choices:
        return st.one_of(st.sampled_from(spec.choices), st.text(max_size=8))
    lo = -1e6 if spec.minimum is None else spec.minimum
    hi = 1e6 if spec.maximum is None else spec.maximum
    edges = st.sampled_from([lo, hi, lo - 1e-9, hi * (1 + 1e-9) + 1e-9, 0.0, -0.0, 1e308, -1e308])
    number = st.one_of(edges, st.floats(min(lo, hi), max(lo, hi)), doubles)
    if spec.kind == "double":
        return number
    if spec.kind == "integer":
        return st.one_of(st.integers(int(lo) - 2, int(min(hi, 2**62)) + 2), INT64)
    if spec.kind == "double_array":
        return st.lists(number, min_size=1, max_size=(spec.length or 3) + 2)
    if spec.kind == "bool":
        return st.booleans()
    return st.one_of(st.text(max_size=8), st.lists(st.text(max_size=5), min_size=1, max_size=4))


def _valid(spec: ParamSpec) -> st.SearchStrategy[Any]:
    """Values that the spec alone allows (a set may still be refused as a whole: stability,
    reachability, read-only)."""
    if spec.choices:
        return st.sampled_from(spec.choices)
    if spec.kind in ("double", "double_array"):
        lo = -1e6 if spec.minimum is None else spec.minimum
        hi = 1e6 if spec.maximum is None else spec.maximum
        number = st.floats(lo, hi, exclude_min=spec.minimum_exclusive)
        if spec.kind == "double":
            return number
        return st.lists(number, min_size=spec.length or 1, max_size=spec.length or 4)
    if spec.kind == "integer":
        lo = -(2**62) if spec.minimum is None else int(spec.minimum)
        return st.integers(lo, 2**62 if spec.maximum is None else int(spec.maximum))
    return _near(spec)


ANY_VALUE = st.one_of(
    st.booleans(),
    INT64,
    doubles,
    st.text(max_size=10),
    st.lists(st.booleans(), min_size=1, max_size=4),
    st.lists(INT64, min_size=1, max_size=4),
    st.lists(doubles, min_size=1, max_size=6),
    st.lists(st.text(max_size=5), min_size=1, max_size=4),
)


def parameter_sets(node: str) -> st.SearchStrategy[list[tuple[str, Any]]]:
    table = specs(node)
    names = st.one_of(st.sampled_from(sorted(runtime_names(node))), st.sampled_from(sorted(table)))
    declared = names.flatmap(
        lambda name: st.tuples(
            st.just(name), st.one_of(_valid(table[name]), _valid(table[name]), _near(table[name]), ANY_VALUE)
        )
    )
    unknown = st.tuples(st.one_of(st.text(min_size=1, max_size=12), st.sampled_from(["law.", "tde", "x" * 300])),
                        ANY_VALUE)
    one_valid = st.sampled_from(sorted(runtime_names(node))).flatmap(
        lambda name: st.tuples(st.just(name), _valid(table[name]))
    )
    return st.one_of(
        st.lists(one_valid, min_size=1, max_size=2),  # mostly accepted: are they within range?
        st.lists(st.one_of(declared, declared, declared, unknown), min_size=1, max_size=4),
    )


def _parameters(items: list[tuple[str, Any]]) -> list[Parameter]:
    try:
        return [Parameter(name, value=value) for name, value in items]
    except (TypeError, ValueError):
        assume(False)  # not a ROS parameter value: no client can send it
        raise


def _snapshot(node: Any, names: list[str]) -> list[Any]:
    return [repr(to_python(node.get_parameter(n).value)) for n in names]  # repr: NaN-exact


def _check_set(node: Any, node_name: str, working: Any, items: list[tuple[str, Any]]) -> None:
    names = sorted(specs(node_name))
    params = _parameters(items)
    before = _snapshot(node, names)
    try:
        result = node.set_parameters_atomically(params)
    except ParameterNotDeclaredException:
        accepted = False  # what the parameter service answers for an unknown name
    else:
        accepted = result.successful
        assert accepted or result.reason, "a refusal says why"
    event("accepted" if accepted else "refused")
    if not accepted:
        assert _snapshot(node, names) == before, f"a refused set {items!r} changed a parameter"
        return
    table = specs(node_name)
    for name in names:
        value = to_python(node.get_parameter(name).value)
        meant = validate(table[name], value)  # raises if out of its declared range
        assert working()[name] == meant, f"{name}: the node works with {working()[name]!r}, its parameter is {value!r}"


@pytest.fixture(params=[CONTROLLER_NODE, SIM_NODE])
def node(request: pytest.FixtureRequest, ros_node: Any) -> Iterator[Any]:
    with in_process(request.param, ros_node.context) as n:
        yield n


def _working(node: Any) -> Any:
    """The values the node works with: the controller's checked settings, the simulator's values."""
    return node.core.settings.values if node.get_name() == CONTROLLER_NODE else node.values


@FAST
@given(st.data())
def test_a_random_parameter_set_is_refused_whole_or_applied_within_range(node: Any, data: st.DataObject) -> None:
    name = node.get_name()
    _check_set(node, name, lambda: _working(node), data.draw(parameter_sets(name)))


@pytest.fixture
def controller(ros_node: Any) -> Iterator[Any]:
    with in_process(CONTROLLER_NODE, ros_node.context) as n:
        yield n


@pytest.mark.parametrize("value", [100.0, [100.0], 100])
def test_one_number_for_the_per_joint_effort_limit_is_kept_as_given_and_worked_with_per_joint(
    controller: Any, value: Any
) -> None:
    # Found by the fuzzing above: the default's one value per joint given as one number is
    # accepted while active (it changes nothing); the parameter keeps the ROS type it was given
    # in (dynamic typing), the controller works with the value for each joint.
    result = controller.set_parameters_atomically([Parameter("effort_limit", value=value)])
    assert result.successful, result.reason
    assert to_python(controller.get_parameter("effort_limit").value) == value
    assert _working(controller)["effort_limit"] == [100.0, 100.0]
    assert controller.core.settings.limits.effort == (100.0, 100.0)


def test_a_set_that_breaks_a_check_numerically_is_refused_not_a_crash(controller: Any) -> None:
    # Found by the fuzzing above: control_period = 5e-324 s (inside (0, 0.1]) overflowed the
    # TDE stability analysis into numpy's LinAlgError, which escaped the parameter callback;
    # through the parameter service that stopped the controller.
    before = _snapshot(controller, sorted(specs(CONTROLLER_NODE)))
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # the overflow is the reason, not a warning
        result = controller.set_parameters_atomically([Parameter("control_period", value=5e-324)])
    assert not result.successful and "cannot be used" in result.reason
    assert "FloatingPointError: overflow" in result.reason
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        result = controller.set_parameters_atomically([Parameter("impedance.mass", value=[5e-324, 20.0])])
    assert not result.successful and "FloatingPointError: overflow" in result.reason
    assert _snapshot(controller, sorted(specs(CONTROLLER_NODE))) == before
