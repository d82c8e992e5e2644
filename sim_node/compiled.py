"""The in-process runner compiled: `simulation.simulate`'s loop (sensors, actuator delay, the
controller's step and law, the plant) as one numba function, ~10× faster, for sweeps.

A run is the single-run runner's to the last bit (test/test_compiled.py compares every recorded
sample and the counters on a spread of configurations):
- set-up is `simulation.set_up` (the same validation, controller and world), and step 0 is
  `simulation.python_step`, taken by the Python controller, so the laws' bumpless resets (numpy
  arithmetic) are theirs; the state the Python objects hold after it is copied into arrays;
- steps 1 … n − 1 run in `_loop`: the world of `world.py` / `sensors.py` and the controller of
  `core/controller.py` in the same float operations; the arm's kinematics, the reference and
  the laws are core's own kernels (`arm.planar_task_kinematics`, `trajectory.minimum_jerk`, each
  law's `*_step`, the functions the Python classes call), compiled with numba by
  `jit.jit_family`, with the law's gain and state rows (`ControlLaw.gain_rows`, `state_rows`)
  as float64 arrays; the plant runs through the same compiled kernels of `dynamics.py`; the
  sensor noise is the generator's stream drawn before the loop, in the blocks
  `SensorChain._normals` draws;
- what the loop does not carry is left to the single-run runner: a run with events, or one whose
  law gave a non-finite torque (the controller restarts the law then, with numpy), is re-run by
  `simulate`, and a run of a law whose kernel `_law_update` does not call (COMPILED_LAWS: a law
  added to the registry is one file and one line, and runs uncompiled until its kernel is
  called here) is `simulate`'s from the start (`simulate_compiled` says which it did in
  `Run.compiled`). Whoever chooses this runner for many runs says which laws run uncompiled
  with `warn_uncompiled`, once;
- the loop's controller reads the force as the sensors give it and follows the task from t = 0:
  a controller whose F/T chain is not the identity (`ft.offset`, `wrench.frame: tool`,
  `ft.filter_cutoff`), or whose reference is not the task without an approach, is `simulate`'s
  as well.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
from numba import njit

from imcic_ros.core.arm import planar_task_kinematics
from imcic_ros.core.laws import ArmState, ControlLaw, DbIc, ImcTde, ImIc, PbIc, law_class
from imcic_ros.core.laws.base import G_COEF, planar_model_based_torque, planar_task_force
from imcic_ros.core.laws.db_ic import db_ic_acceleration
from imcic_ros.core.laws.im_ic import im_ic_acceleration
from imcic_ros.core.laws.imc_tde import imc_tde_applied, imc_tde_step
from imcic_ros.core.laws.pb_ic import pb_ic_acceleration
from imcic_ros.core.laws.tde_estimators import G_COULOMB, G_CV, planar_coulomb_force
from imcic_ros.core.reference import TaskReference
from imcic_ros.core.trajectory import minimum_jerk
from imcic_ros.errors import UnknownLawError
from imcic_ros.sim.dynamics import rk4_period, stick_slip_period, tip_state
from imcic_ros.sim.sensors import NOISE_BLOCK, VELOCITY_ESTIMATES
from imcic_ros.sim.simulation import Run, SetUp, finish, python_step, set_up, simulate
from sim_node.jit import jit_family

__all__ = ["COMPILED_LAWS", "simulate_compiled", "uncompiled_laws", "warn_uncompiled"]

log = logging.getLogger(__name__)

#: The laws that `_loop` carries (`_law_update` calls their kernels), by class: a subclass is
#: another law, which may compute otherwise.
COMPILED_LAWS: tuple[type[ControlLaw], ...] = (DbIc, PbIc, ImIc, ImcTde)
#: Law codes of `_law_update`, in the order of COMPILED_LAWS.
DB_IC, PB_IC, IM_IC, IMC_TDE = range(4)

# Sensor parameters `p` (float64 array).
P_STEP, P_VEL, P_ALPHA, P_QN, P_VN, P_FN, P_FRES, P_DELAY, P_IDEAL, P_L, P_TOOL, P_BX, P_BY = range(13)
# Status of `_loop`.
OK, FAULT = 0, 1


def simulate_compiled(
    controller_values: Mapping[str, Any] | None = None,
    sim_values: Mapping[str, Any] | None = None,
    duration: float | None = None,
) -> Run:
    """`simulation.simulate` without events, compiled (module docstring); the same Run."""
    setup = set_up(controller_values, sim_values, duration)
    if type(setup.controller.law) not in COMPILED_LAWS:
        return _fallback(controller_values, sim_values, duration)
    python_step(setup, 0, [])
    if not _carried(setup):
        return _fallback(controller_values, sim_values, duration)
    if setup.steps > 1:
        if setup.controller.faults or not _run_loop(setup):
            return _fallback(controller_values, sim_values, duration)
    run = finish(setup)
    run.compiled = True
    return run


def _fallback(
    controller_values: Mapping[str, Any] | None, sim_values: Mapping[str, Any] | None, duration: float | None
) -> Run:
    run = simulate(controller_values, sim_values, duration)
    run.compiled = False
    return run


def _carried(setup: SetUp) -> bool:
    """Does `_loop` carry this controller after its first step: the force read as measured, the
    task's knots from t = 0, one torque limit, no rate limit and no guard (module docstring)?"""
    ctl = setup.controller
    chain, ref = ctl.force, ctl.reference
    identity = chain.offset == (0.0, 0.0) and chain.frame == "base" and chain.filter is None
    plain_task = isinstance(ref, TaskReference) and ref.approach is None and ref.t0 == 0.0
    # The loop saturates at one limit for both joints, with neither a rate limit nor the guard.
    limits = ctl.settings.limits
    plain_limits = limits.effort[0] == limits.effort[1] and limits.rate == 0.0 and ctl.guard.off
    return identity and plain_task and plain_limits and ctl.breach is None


def uncompiled_laws(laws: Iterable[str]) -> list[str]:
    """The registered laws among `laws` (names, in order, each once) that the compiled loop
    does not carry; an unknown name is left to the run, which refuses it."""
    out: list[str] = []
    for name in dict.fromkeys(laws):
        try:
            cls = law_class(name)
        except UnknownLawError:
            continue
        if cls not in COMPILED_LAWS:
            out.append(name)
    return out


def warn_uncompiled(laws: Iterable[str]) -> list[str]:
    """Say in one log line (a warning) which of `laws` run uncompiled, and why; returns them."""
    slow = uncompiled_laws(laws)
    if slow:
        log.warning(
            "%s: not compiled by sim_node/compiled.py (only %s are), so %s runs go uncompiled "
            "through the Python runner (imcic_ros.sim.simulation): the same runs, about 10x slower",
            ", ".join(slow),
            ", ".join(cls.name for cls in COMPILED_LAWS),
            "its" if len(slow) == 1 else "their",
        )
    return slow


def _rows(rows: Sequence[Sequence[float]]) -> np.ndarray:
    """Rows of floats as one float64 array, each row padded with zeros to the longest (the
    kernels read a row only as far as it goes)."""
    width = max((len(r) for r in rows), default=1) or 1
    out = np.zeros((max(len(rows), 1), width))
    for i, r in enumerate(rows):
        out[i, : len(r)] = r
    return out


def _law_arrays(setup: SetUp) -> tuple[int, np.ndarray, np.ndarray]:
    """The law's code, its gain rows and its state rows after step 0, as `_loop` takes them."""
    law = setup.controller.law
    code = COMPILED_LAWS.index(type(law))
    return code, _rows(law.gain_rows), _rows(getattr(law, "state_rows", ()))


def _noise(setup: SetUp) -> np.ndarray:
    """The sensors' standard normals of every period, (n, k): the generator's stream drawn in
    the blocks of `SensorChain._normals`."""
    chain = setup.world.sensors
    p = chain.params
    k = p.noise_columns
    if not (p.noisy and not p.ideal):
        return np.zeros((setup.steps, 0))
    rng = np.random.default_rng(p.seed)
    blocks = [rng.standard_normal((NOISE_BLOCK, k)) for _ in range(-(-setup.steps // NOISE_BLOCK))]
    return np.concatenate(blocks)


def _run_loop(setup: SetUp) -> bool:
    """Steps 1 … n − 1 of `setup` (step 0 taken) into setup.rec, the Python objects' counters
    updated; False if the loop stopped at a law fault (the run is then not complete)."""
    world, ctl = setup.world, setup.controller
    plant, chain, act = world.plant, world.sensors, world.actuator
    sp = chain.params
    p = np.zeros(13)
    p[P_STEP], p[P_VEL] = sp.encoder_step, VELOCITY_ESTIMATES.index(sp.velocity)
    p[P_ALPHA], p[P_QN], p[P_VN] = chain._alpha, sp.position_noise, sp.velocity_noise_used
    p[P_FN], p[P_FRES], p[P_DELAY] = sp.force_noise, sp.force_resolution, sp.delay_steps
    p[P_IDEAL], p[P_L] = 1.0 if sp.ideal else 0.0, chain.period
    p[P_TOOL], (p[P_BX], p[P_BY]) = 1.0 if sp.wrench_frame == "tool" else 0.0, sp.force_bias
    # The sensor chain's memory: the last reported angles, the filtered velocity and the queue
    # of delayed measurements (q, q̇, F_e per entry, oldest first).
    q_prev = chain._q_prev if chain._q_prev is not None else (0.0, 0.0)
    mem = np.array([*q_prev, *chain._v_filt])
    queue = np.array([(*m.q, *m.dq, *m.f_ext) for m in chain._delayed.pending()], dtype=float).reshape(-1, 6)
    actq = np.array(list(act._queue), dtype=float).reshape(-1, 2)
    traj = ctl.settings.trajectory
    segments = np.array(traj._segments, dtype=float).reshape(-1, 6)
    ends = np.array(traj._ends, dtype=float)
    law, g, s = _law_arrays(setup)
    l1, l2 = ctl.law.config.planar_model.link_lengths
    x = np.array(plant._x, dtype=float)
    counts = np.array([ctl.steps, ctl.saturated_steps, ctl.faults], dtype=np.int64)
    status = _LOOP(
        plant._c,
        1 if plant._kernel is stick_slip_period else 0,
        plant.params.period / plant.substeps,
        plant.substeps,
        plant.params.period,
        x,
        p,
        _noise(setup),
        mem,
        queue,
        actq,
        law,
        g,
        s,
        l1,
        l2,
        np.asarray(traj.times, dtype=float),
        segments,
        ends,
        float(ctl.settings.limits.effort[0]),
        setup.rec,
        counts,
    )
    if status != OK:
        return False
    ctl.steps, ctl.saturated_steps, ctl.faults = (int(v) for v in counts)
    plant._x = (float(x[0]), float(x[1]), float(x[2]), float(x[3]))
    plant.steps = setup.steps
    return True


@njit(cache=True)
def _quantised_floor(x: float, step: float) -> float:
    """`sensors._quantised(x, step, math.floor)`."""
    n = np.floor(x / step)
    return n * step if n != 0.0 else math.copysign(0.0, x) * step


@njit(cache=True)
def _quantised_round(x: float, step: float) -> float:
    """`sensors._quantised(x, step, round)`: half to even."""
    n = np.rint(x / step)
    return n * step if n != 0.0 else math.copysign(0.0, x) * step


def _law_update(law: int, g: Any, s: Any, state: ArmState, ref: Any, u: Any, out: Any) -> None:
    """τ_k of the law `law` (a code of COMPILED_LAWS) into out: its kernel, state rows s advanced;
    a model-based law's task acceleration into u, mapped by the closed form's eq. (5), as
    `ModelBasedLaw.update` does on the planar arm."""
    if law == IMC_TDE:  # as `ImcTde.update`: F_c of the reference when tde.coulomb is set
        c = g[G_COULOMB]
        f_c = planar_coulomb_force(state.jac, ref.dx, c, g[G_CV][0]) if c[0] != 0.0 or c[1] != 0.0 else (0.0, 0.0)
        imc_tde_step(g, s, state, ref, f_c, out)
        return
    if law == DB_IC:
        db_ic_acceleration(g, state, ref, u)
    elif law == PB_IC:
        pb_ic_acceleration(g, s, state, ref, u)
    else:
        im_ic_acceleration(g, state, ref, u)
    out[0], out[1] = planar_model_based_torque(g[G_COEF], state, u[0], u[1])


def _law_applied(law: int, g: Any, s: Any, state: ArmState, t0: float, t1: float) -> None:
    """The law's `applied` (saturation): imc_tde keeps F_u = J⁻ᵀ τ; the others keep nothing."""
    if law == IMC_TDE:
        imc_tde_applied(g, s, planar_task_force(state.jac, t0, t1))


def _loop(
    c, stick_slip, h, substeps, period, x, p, noise, mem, queue, actq,
    law, g, s, l1, l2, times, segments, ends, limit, rec, counts,
):  # type: ignore[no-untyped-def]  # fmt: skip
    """Steps 1 … n − 1 (module docstring); returns OK or FAULT."""
    n = rec.shape[0]
    ideal = p[P_IDEAL] != 0.0
    vel = int(p[P_VEL])
    d = int(p[P_DELAY])
    a = actq.shape[0]
    L = p[P_L]
    tau = np.empty(2)
    u = np.empty(2)  # a model-based law's task acceleration
    head = 0  # the oldest entry of the measurement queue (a ring of d)
    ahead = 0  # the oldest command of the actuator queue (a ring of a)
    for k in range(1, n):
        # ---- world.observe: plant.truth, sensors.sense ------------------------------------
        q1, q2, w1, w2 = x[0], x[1], x[2], x[3]
        t_true = k * period
        y, dy = tip_state(c, q1, q2, w1, w2)
        depth = y - c[12]
        fy = 0.0
        if depth > 0.0:
            fy = c[13] * depth + c[14] * dy
            fy = fy if fy > 0.0 else 0.0  # max(0.0, ·)
        if ideal:
            mq0, mq1, mw0, mw1, mf0, mf1 = q1, q2, w1, w2, 0.0, fy
        else:
            i = 0
            s0, s1 = q1, q2
            if p[P_QN] != 0.0:
                std = p[P_QN]
                s0, s1 = s0 + (0.0 + std * noise[k, 0]), s1 + (0.0 + std * noise[k, 1])
                i = 2
            step = p[P_STEP]
            if step != 0.0:
                s0, s1 = _quantised_floor(s0, step), _quantised_floor(s1, step)
            if vel == 0:
                v0, v1 = w1, w2
                if p[P_VN] != 0.0:
                    std = p[P_VN]
                    v0, v1 = v0 + (0.0 + std * noise[k, i]), v1 + (0.0 + std * noise[k, i + 1])
                    i += 2
            else:
                v0, v1 = (s0 - mem[0]) / L, (s1 - mem[1]) / L
                if vel == 2:
                    al = p[P_ALPHA]
                    mem[2], mem[3] = mem[2] + al * (v0 - mem[2]), mem[3] + al * (v1 - mem[3])
                    v0, v1 = mem[2], mem[3]
            mem[0], mem[1] = s0, s1
            g0, g1 = 0.0, fy
            if p[P_TOOL] != 0.0:  # force_sensor.base_to_tool at the true angles
                cs, sn = math.cos(q1 + q2), math.sin(q1 + q2)
                g0, g1 = cs * g0 + sn * g1, -sn * g0 + cs * g1
            if p[P_BX] != 0.0 or p[P_BY] != 0.0:
                g0, g1 = g0 + p[P_BX], g1 + p[P_BY]
            if p[P_FN] != 0.0:
                std = p[P_FN]
                g0, g1 = g0 + (0.0 + std * noise[k, i]), g1 + (0.0 + std * noise[k, i + 1])
            if p[P_FRES] != 0.0:
                g0, g1 = _quantised_round(g0, p[P_FRES]), _quantised_round(g1, p[P_FRES])
            if d == 0:
                mq0, mq1, mw0, mw1, mf0, mf1 = s0, s1, v0, v1, g0, g1
            else:
                old = queue[head]
                mq0, mq1, mw0, mw1, mf0, mf1 = old[0], old[1], old[2], old[3], old[4], old[5]
                queue[head, 0], queue[head, 1], queue[head, 2] = s0, s1, v0
                queue[head, 3], queue[head, 4], queue[head, 5] = v1, g0, g1
                head = (head + 1) % d
        # ---- the stamp, controller.measure -------------------------------------------------
        ns = np.int64(np.rint(t_true * 1e9))  # sim_time.to_stamp / from_stamp
        t_k = float(ns // 1_000_000_000) + float(ns % 1_000_000_000) * 1e-9
        x_k, dx_k, jac, jdqd = planar_task_kinematics(l1, l2, mq0, mq1, mw0, mw1)
        state = ArmState(t_k, (mq0, mq1), (mw0, mw1), (mf0, mf1), x_k, dx_k, jac, jdqd)
        # ---- controller.step ---------------------------------------------------------------
        ref = minimum_jerk(times, segments, ends, t_k)
        _law_update(law, g, s, state, ref, u, tau)
        t0, t1 = tau[0], tau[1]
        if not (math.isfinite(t0) and math.isfinite(t1)):
            return FAULT  # the controller restarts the law (numpy): the single-run runner's job
        if abs(t0) > limit or abs(t1) > limit:
            t0, t1 = min(max(t0, -limit), limit), min(max(t1, -limit), limit)
            counts[1] += 1
            _law_applied(law, g, s, state, t0, t1)
        counts[0] += 1
        row = rec[k]
        row[0], row[1], row[2], row[3], row[4], row[5], row[6] = t_k, mq0, mq1, mw0, mw1, mf0, mf1
        row[7], row[8], row[9], row[10] = x_k[0], x_k[1], dx_k[0], dx_k[1]
        row[11], row[12], row[13], row[14] = ref.x[0], ref.x[1], ref.dx[0], ref.dx[1]
        row[15], row[16], row[17], row[18] = ref.ddx[0], ref.ddx[1], t0, t1
        row[19], row[20], row[21], row[22], row[23], row[24] = q1, q2, w1, w2, 0.0, fy
        # ---- world.step: actuator delay, plant.step ----------------------------------------
        u0, u1 = t0, t1
        if a:
            u0, u1 = actq[ahead, 0], actq[ahead, 1]
            actq[ahead, 0], actq[ahead, 1] = t0, t1
            ahead = (ahead + 1) % a
        if stick_slip:
            e = stick_slip_period(c, q1, q2, w1, w2, u0, u1, h, substeps)
        else:
            e = rk4_period(c, q1, q2, w1, w2, u0, u1, h, substeps)
        x[0], x[1], x[2], x[3] = e[0], e[1], e[2], e[3]
    return OK


#: `_loop` compiled with the kernels it calls (`jit.jit_family`).
_LOOP = jit_family(_loop)["_loop"]
