"""The in-process runner compiled: `simulation.simulate`'s loop (sensors, actuator delay, the
controller's step and law, the plant) as one numba function, ~10× faster, for sweeps.

A run is the single-run runner's to the last bit (test/test_compiled.py compares every recorded
sample and the counters on a spread of configurations):
- set-up is `simulation.set_up` (the same validation, controller and world), and step 0 is
  `simulation.python_step`, taken by the Python controller, so the laws' bumpless resets (numpy
  arithmetic) are theirs; the state the Python objects hold after it is copied into arrays;
- steps 1 … n − 1 run in `_loop`: the world of `world.py` / `sensors.py` and the controller of
  `core/controller.py` in the same float operations, the laws from `compiled_laws.py` (a second
  implementation, pinned to core/laws by the test), the plant through the same compiled kernels
  of `dynamics.py`; the sensor noise is the generator's stream drawn before the loop, in the
  blocks `SensorChain._normals` draws;
- what the loop does not carry is left to the single-run runner: a run with events, or one whose
  law gave a non-finite torque (the controller restarts the law then, with numpy), is re-run by
  `simulate`, and a run of a law without a twin in `compiled_laws.py` (COMPILED_LAWS: a law
  added to the registry is one file and one line, and runs uncompiled) is `simulate`'s from the
  start (`simulate_compiled` says which it did in `Run.compiled`). Whoever chooses this runner
  for many runs says which laws run uncompiled with `warn_uncompiled`, once;
- the loop's controller reads the force as the sensors give it and follows the task from t = 0:
  a controller whose F/T chain is not the identity (`ft.offset`, `wrench.frame: tool`,
  `ft.filter_cutoff`), or whose reference is not the task without an approach, is `simulate`'s
  as well.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np
from numba import njit

from imcic_ros.core.laws import ControlLaw, DbIc, ImcTde, ImIc, PbIc, law_class
from imcic_ros.core.reference import TaskReference
from imcic_ros.errors import UnknownLawError
from imcic_ros.sim.dynamics import rk4_period, stick_slip_period, tip_state
from imcic_ros.sim.sensors import NOISE_BLOCK, VELOCITY_ESTIMATES
from imcic_ros.sim.simulation import Run, SetUp, finish, python_step, set_up, simulate
from sim_node import compiled_laws as cl

__all__ = ["COMPILED_LAWS", "simulate_compiled", "uncompiled_laws", "warn_uncompiled"]

log = logging.getLogger(__name__)

#: The laws that `_loop` carries (their twins in compiled_laws.py), by class: a subclass is
#: another law, which may compute otherwise.
COMPILED_LAWS: tuple[type[ControlLaw], ...] = (DbIc, PbIc, ImIc, ImcTde)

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
            "%s: no compiled twin in sim_node/compiled_laws.py (only %s have one), so %s runs go uncompiled "
            "through the Python runner (imcic_ros.sim.simulation): the same runs, about 10x slower",
            ", ".join(slow),
            ", ".join(cls.name for cls in COMPILED_LAWS),
            "its" if len(slow) == 1 else "their",
        )
    return slow


def _law_code(setup: SetUp) -> int:
    law = setup.controller.law
    if isinstance(law, ImcTde):
        return cl.IMC_TDE if law.matched is None else cl.IMC_TDE_MATCHED
    return {DbIc: cl.DB_IC, PbIc: cl.PB_IC, ImIc: cl.IM_IC}[type(law)]


def _gains(setup: SetUp) -> np.ndarray:
    """The law's gains as `compiled_laws` reads them (G_*), from the Python law's own."""
    law = setup.controller.law
    cfg = law.config
    g = np.zeros(cl.N_GAINS)
    g[cl.G_L1], g[cl.G_L2] = cfg.planar_model.link_lengths
    g[cl.G_A1 : cl.G_G2 + 1] = cfg.planar_model.coefficients
    g[cl.G_B0 : cl.G_B1 + 1] = cfg.damping_over_mass
    g[cl.G_K0 : cl.G_K1 + 1] = cfg.stiffness_over_mass
    g[cl.G_IM0 : cl.G_IM1 + 1] = cfg.inverse_mass
    g[cl.G_PERIOD] = cfg.period
    if isinstance(law, (PbIc, ImIc)):
        g[cl.G_KP0 : cl.G_KP1 + 1] = law.gains.kp
        g[cl.G_KV0 : cl.G_KV1 + 1] = law.gains.kv
    if isinstance(law, ImcTde):
        tg = law.gains
        g[cl.G_GM0 : cl.G_GM1 + 1] = tg.effective_mbar
        g[cl.G_DELAY] = tg.settings.delay_steps
        g[cl.G_DIFF] = 1.0 if tg.settings.difference else 0.0
        g[cl.G_OBS], g[cl.G_IMC] = tg.settings.observer_gain, tg.settings.imc_gain
        g[cl.G_C0 : cl.G_C1 + 1] = tg.coulomb
        g[cl.G_CV] = tg.coulomb_velocity
    return g


def _law_state(setup: SetUp) -> np.ndarray:
    """The Python law's state after step 0 as `compiled_laws` keeps it (S_*)."""
    law = setup.controller.law
    d = law.gains.settings.delay_steps if isinstance(law, ImcTde) and law.matched is not None else 0
    s = np.zeros(cl.state_size(d))
    if isinstance(law, PbIc):
        s[cl.S_XR0 : cl.S_XR1 + 1], s[cl.S_DXR0 : cl.S_DXR1 + 1] = law.xr, law.dxr
        s[cl.S_DDXR0 : cl.S_DDXR1 + 1], s[cl.S_TPREV] = law._ddxr, law._t_prev
    elif isinstance(law, ImcTde):
        s[cl.S_TPREV] = law.t_prev
        s[cl.S_VP0 : cl.S_VP1 + 1], s[cl.S_XP0 : cl.S_XP1 + 1] = law.v_prev, law.x_prev
        s[cl.S_DXP0 : cl.S_DXP1 + 1], s[cl.S_FP0 : cl.S_FP1 + 1] = law.dx_prev, law.f_prev
        s[cl.S_J00 : cl.S_J11 + 1] = (*law.jac[0], *law.jac[1])
        s[cl.S_FC0 : cl.S_FC1 + 1] = law.f_coulomb
        est = law.matched
        if est is not None:
            s[cl.S_H0 : cl.S_H1 + 1], s[cl.S_E0 : cl.S_E1 + 1] = est.h, est.e
            s[cl.S_H10 : cl.S_H11 + 1], s[cl.S_E10 : cl.S_E11 + 1] = est.h1, est.e1
            n = d + 2
            s[cl.S_HIST : cl.S_HIST + 2 * n] = np.ravel(est.forces)
            s[cl.S_HIST + 2 * n : cl.S_HIST + 4 * n] = np.ravel(est.models)
    return s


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
    ends = np.array([*traj._ends[0], *traj._ends[1]])
    x = np.array(plant._x, dtype=float)
    counts = np.array([ctl.steps, ctl.saturated_steps, ctl.faults], dtype=np.int64)
    status = _loop(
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
        _law_code(setup),
        _gains(setup),
        _law_state(setup),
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


@njit(cache=True)
def _loop(
    c, stick_slip, h, substeps, period, x, p, noise, mem, queue, actq,
    law, g, s, times, segments, ends, limit, rec, counts,
):  # type: ignore[no-untyped-def]  # fmt: skip
    """Steps 1 … n − 1 (module docstring); returns OK or FAULT."""
    n = rec.shape[0]
    ideal = p[P_IDEAL] != 0.0
    vel = int(p[P_VEL])
    d = int(p[P_DELAY])
    a = actq.shape[0]
    L = p[P_L]
    m = np.empty(17)  # the measurement row: t, q, q̇, F_e, x, ẋ, J (rows), J̇q̇
    r = np.empty(6)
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
        kin = cl.task_kinematics(g[cl.G_L1], g[cl.G_L2], mq0, mq1, mw0, mw1)
        m[0], m[1], m[2], m[3], m[4], m[5], m[6] = t_k, mq0, mq1, mw0, mw1, mf0, mf1
        for j in range(10):
            m[7 + j] = kin[j]
        # ---- controller.step ---------------------------------------------------------------
        cl.reference(times, segments, ends, t_k, r)
        t0, t1 = cl.law_update(law, g, s, m, r)
        if not (math.isfinite(t0) and math.isfinite(t1)):
            return FAULT  # the controller restarts the law (numpy): the single-run runner's job
        if abs(t0) > limit or abs(t1) > limit:
            t0, t1 = min(max(t0, -limit), limit), min(max(t1, -limit), limit)
            counts[1] += 1
            cl.law_applied(law, g, s, t0, t1)
        counts[0] += 1
        row = rec[k]
        row[0] = t_k
        for j in range(10):
            row[1 + j] = m[1 + j] if j < 6 else m[7 + j - 6]
        row[11], row[12], row[13], row[14], row[15], row[16] = r[0], r[1], r[2], r[3], r[4], r[5]
        row[17], row[18] = t0, t1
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
