"""core/measurements.py: the controller's joint map and state–wrench pairing, and the bag
reader's rebuilding of them with the same rules: a recorded sequence fed through the node's
`Pairing` (in its order of arrival) and through the bag's `paired_stamps` (its sorted stamps)
gives the same pairs, and the bag's forces are the node's F/T chain's, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from imcic_ros.bags.controller_inputs import ControllerInputs, base_forces
from imcic_ros.core.force_sensor import ForceSensorChain
from imcic_ros.core.measurements import NS, JointMap, Pairing, max_age_ns, paired_stamps
from imcic_ros.core.parameters import CONTROLLER_NODE, SIM_NODE

PERIOD_NS = 1_000_000  # 1 kHz
PARAMETERS_OF = {f"/{CONTROLLER_NODE}": {}, f"/{SIM_NODE}": {}}
Arrivals = list[tuple[str, int, float]]  # ("state" | "wrench", stamp ns, force x)


def _key(ns: int) -> tuple[int, int]:
    return divmod(ns, NS)


def _through_the_node(arrivals: Arrivals, mode: str, max_age_s: float) -> dict[int, float]:
    """state stamp (ns) → the force of its wrench, for each measurement the node's Pairing
    makes of messages arriving in this order: ("state" | "wrench", stamp ns, force x)."""
    pairing = Pairing(mode, max_age_s)
    pairs = {}
    for kind, ns, fx in arrivals:
        if kind == "state":
            m = pairing.add_state(_key(ns), (0.0, 0.0), (0.0, 0.0), None)
        else:
            m = pairing.add_wrench(_key(ns), (fx, 0.0))
        if m is not None:
            pairs[m.key[0] * NS + m.key[1]] = m.force[0]
    return pairs


def _through_the_bag(arrivals: Arrivals, answered: list[int], window_ns: int | None) -> dict[int, float]:
    """The same, from the record of those messages: sorted unique stamps, of a stamp recorded
    twice the last; the states the controller `answered` are those of its references."""
    states = np.array(sorted({ns for kind, ns, _ in arrivals if kind == "state"}), dtype=np.int64)
    forces = {ns: fx for kind, ns, fx in arrivals if kind == "wrench"}
    wrenches = np.array(sorted(forces), dtype=np.int64)
    keys, at, unpaired = paired_stamps(states, wrenches, np.array(sorted(answered), dtype=np.int64), window_ns)
    assert unpaired == 0  # each answered state had a wrench
    return {int(k): forces[int(wrenches[i])] for k, i in zip(keys, at)}


def test_by_stamp_the_bag_pairs_what_the_node_paired_whatever_the_order_of_arrival() -> None:
    rng = np.random.default_rng(3)
    arrivals: Arrivals = []
    for k in range(400):
        ns = 5 * NS + k * PERIOD_NS
        pair = [("state", ns, 0.0), ("wrench", ns, float(k))]
        if rng.random() < 0.5:
            pair.reverse()  # the wrench first: whichever comes first
        if k % 37 == 5:
            pair = pair[:1]  # a message lost: that state is not measured
        arrivals += pair
    node = _through_the_node(arrivals, "stamp", 0.0)
    assert 380 < len(node) < 400
    assert _through_the_bag(arrivals, list(node), None) == node


@pytest.mark.parametrize("offset_ns", [0, -300_000])
def test_latest_the_bag_pairs_what_the_node_paired_when_a_wrench_is_stamped_before_its_state(offset_ns: int) -> None:
    # A stand-alone F/T driver at the states' rate, its stamps at or before theirs, each wrench
    # arriving before the state of its period; a gap of 30 ms in the wrenches (max_age 10 ms).
    arrivals: Arrivals = []
    for k in range(300):
        ns = 1_700_000_000 * NS + k * PERIOD_NS
        if not 100 <= k < 130:
            arrivals.append(("wrench", ns + offset_ns, float(k)))
        arrivals.append(("state", ns, 0.0))
    node = _through_the_node(arrivals, "latest", 0.01)
    # The states more than 10 ms after the last wrench (99's) are unpaired: from 110 on, or 109 on.
    assert len(node) == 300 - 20 - (1 if offset_ns else 0)
    assert _through_the_bag(arrivals, list(node), max_age_ns(0.01)) == node


def test_latest_a_record_takes_the_nearest_wrench_where_the_node_took_the_newest_received() -> None:
    # Stamped 0.3 ms after its state, a wrench arrives after it: the node pairs the state with the
    # wrench before (0.7 ms off), the record (no order of arrival) with the nearest (0.3 ms off).
    arrivals: Arrivals = []
    for k in range(50):
        ns = 1_700_000_000 * NS + k * PERIOD_NS
        arrivals += [("state", ns, 0.0), ("wrench", ns + 300_000, float(k))]
    node = _through_the_node(arrivals, "latest", 0.01)
    bag = _through_the_bag(arrivals, list(node), max_age_ns(0.01))
    assert all(bag[ns] == node[ns] + 1.0 for ns in node)


def test_the_joints_are_found_by_name_and_need_a_position_and_a_velocity() -> None:
    joints = JointMap(("shoulder", "elbow"))
    assert joints.measured(["elbow", "shoulder", "gripper"], 3, 3) == (1, 0)
    assert joints.measured(["elbow", "shoulder"], 2, 1) is None  # no velocity of the shoulder
    assert joints.measured(["elbow", "wrist"], 2, 2) is None
    assert joints.index(["shoulder", "elbow", "shoulder"]) == (0, 1)  # the first of a repeated name
    names = ("wrist", "elbow", "shoulder")
    assert joints.index(names) == (2, 1) and joints.index(tuple(names)) == (2, 1)  # cached, the same


def test_the_bags_forces_are_the_node_chains_bit_for_bit() -> None:
    # A biased sensor in the tool frame, and a tare at 1 s that changes the offset.
    rng = np.random.default_rng(7)
    n = 2000
    t = np.arange(n) * 1e-3
    raw = rng.normal(0.0, 20.0, (n, 2))
    q = rng.uniform(-3.0, 3.0, (n, 2))
    parameters = {**PARAMETERS_OF, f"/{CONTROLLER_NODE}": {"wrench.frame": "tool", "ft.offset": [1.5, -2.25]}}
    changes = [(1.0, f"/{CONTROLLER_NODE}", {"ft.offset": [0.75, 3.0]})]
    bag = base_forces(raw.copy(), q, t, parameters, changes)
    first = ForceSensorChain((1.5, -2.25), "tool", 0.0, 1e-3, 1)
    node = first.continued_by(ForceSensorChain((0.75, 3.0), "tool", 0.0, 1e-3, 1))
    want = [
        (first if tk < 1.0 else node)((float(f[0]), float(f[1])), (float(qk[0]), float(qk[1])))
        for tk, f, qk in zip(t, raw, q)
    ]
    np.testing.assert_array_equal(bag, np.array(want))


def test_a_recorded_max_age_is_paired_in_the_nodes_window() -> None:
    recorded = {"wrench.pairing": "latest", "wrench.max_age": 0.0123}
    inputs = ControllerInputs.of({**PARAMETERS_OF, f"/{CONTROLLER_NODE}": recorded}, [])
    assert inputs.window_ns == Pairing("latest", 0.0123).max_age_ns == 12_300_000
