"""The in-process runner: the plant and the controller core in one loop, no ROS.

Timing is that of the ROS lockstep mode: at step k the plant is measured, the controller
computes τ_k from that measurement, and the plant integrates [t_k, t_k + L] with τ_k held.
Parameter changes scheduled at sim time t take effect at the first step with t_k ≥ t, as a
`ros2 param set` answered between two steps would.

The sensor chain is the node's (imcic_ros/sim/sensors.py: the force's frame and bias, the effort's
noise); what only messages carry is not modelled here: `clock` (the steps are the time),
`joints` and `sensors.joint_order` (names), and `sensors.wrench_stamp_offset` (a state and
its wrench are paired by the step, not by their stamps).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from imcic_ros.core.controller import ImpedanceController
from imcic_ros.core.parameters import SIM_NODE, defaults, merge, runtime_names
from imcic_ros.core.samples import Samples
from imcic_ros.core.sim_time import from_stamp, to_stamp
from imcic_ros.errors import ParameterError
from imcic_ros.sim.world import World, world_from_parameters

__all__ = ["Event", "Run", "SetUp", "finish", "python_step", "set_up", "simulate"]


@dataclass(frozen=True)
class Event:
    """Set parameters of `node` ("controller" or "sim") at sim time `t` (s)."""

    t: float
    node: Literal["controller", "sim"]
    changes: Mapping[str, Any]


@dataclass
class Run:
    """A finished in-process run: the samples, the controller that ran it and its counters."""

    samples: Samples
    controller: ImpedanceController
    sim_values: dict[str, Any]
    q: np.ndarray = field(repr=False)
    dq: np.ndarray = field(repr=False)
    events: tuple[Event, ...] = ()
    #: Made by the compiled loop (sim_node/compiled.py), not step by step in Python.
    compiled: bool = False


def simulate(
    controller_values: Mapping[str, Any] | None = None,
    sim_values: Mapping[str, Any] | None = None,
    duration: float | None = None,
    events: Iterable[Event] = (),
    progress: Callable[[int, int], None] | None = None,
) -> Run:
    """Run the scenario in-process for `duration` s (default: the simulator's `duration`)."""
    setup = set_up(controller_values, sim_values, duration)
    pending = sorted(events, key=lambda e: e.t)
    every = max(1, setup.steps // 100)
    for k in range(setup.steps):
        setup.sim = python_step(setup, k, pending)
        if progress is not None and k % every == 0:
            progress(k, setup.steps)
    return finish(setup, tuple(events))


@dataclass
class SetUp:
    """A run before its first step: the validated simulator values, the controller, the world,
    the number of steps and the record of one row per step (see `python_step`)."""

    sim: dict[str, Any]
    controller: ImpedanceController
    world: World
    steps: int
    rec: np.ndarray = field(repr=False)


def set_up(
    controller_values: Mapping[str, Any] | None, sim_values: Mapping[str, Any] | None, duration: float | None
) -> SetUp:
    """Validate both parameter sets and build the controller and the world of a run; raises
    ParameterError (or a subclass) with the reason."""
    sim = merge(SIM_NODE, defaults(SIM_NODE), sim_values or {})
    controller = ImpedanceController(controller_values)
    world = world_from_parameters(sim)
    period = world.period
    ctl_period = controller.settings.law_config.period
    if not math.isclose(period, ctl_period, rel_tol=1e-9):
        raise ParameterError(
            f"the controller's control_period ({ctl_period} s) must equal 1/rate_hz of the simulator ({period} s)"
        )
    duration = float(sim["duration"] if duration is None else duration)
    if not duration > 0.0:
        raise ParameterError(f"an in-process run needs a duration > 0 s, got {duration}")
    n = round(duration / period)
    # One row per step (t, q, q̇, F_e, x, ẋ, x_d, ẋ_d, ẍ_d, τ, true q, q̇, F_e), written in one
    # assignment: the per-step bookkeeping must stay small beside the step itself.
    return SetUp(sim, controller, world, n, np.empty((n, 25)))


def python_step(setup: SetUp, k: int, pending: list[Event]) -> dict[str, Any]:
    """Step k of the run: the events due, measure, τ_k into row k of `setup.rec`, integrate;
    returns the simulator's values (changed by an event)."""
    world, controller, sim = setup.world, setup.controller, setup.sim
    m, truth = world.observe()
    t_k = from_stamp(*to_stamp(m.t))  # as the controller node reads the stamp
    while pending and pending[0].t <= t_k + 1e-12:
        ev = pending.pop(0)
        if ev.node == "controller":
            controller.set_parameters(ev.changes)
        else:
            runtime = runtime_names(SIM_NODE)
            if set(ev.changes) - runtime:
                raise ParameterError(
                    f"only {', '.join(sorted(runtime))} of the simulator can change while it runs, "
                    f"not {', '.join(sorted(set(ev.changes) - runtime))} (read-only)"
                )
            sim = merge(SIM_NODE, sim, ev.changes)
            world.set_runtime(sim)
    state = controller.measure(t_k, m.q, m.dq, m.f_ext)
    out = controller.step(state)
    ref = out.reference
    setup.rec[k] = (
        t_k,
        *state.q,
        *state.dq,
        *state.f_ext,
        *state.x,
        *state.dx,
        *ref.x,
        *ref.dx,
        *ref.ddx,
        *out.tau,
        *truth.q,
        *truth.dq,
        *truth.f_ext,
    )
    world.step(out.tau)
    return sim


def finish(setup: SetUp, events: tuple[Event, ...] = ()) -> Run:
    """The Run of a set-up whose every row is recorded."""
    rec = setup.rec
    t = rec[:, 0].copy()
    q, dq, fe, x, dx, xd, dxd, ddxd, tau, q_true, dq_true, f_true = (rec[:, i : i + 2].copy() for i in range(1, 25, 2))
    x_true, dx_true = setup.world.plant.params.arm.tip_states(q_true, dq_true)
    samples = Samples(t, x, dx, fe, xd, dxd, ddxd, tau, x_true=x_true, dx_true=dx_true, f_true=f_true)
    return Run(samples, setup.controller, setup.sim, q, dq, events)
