"""The controller core: parameters → trajectory + law, and one `step` per measurement.

This is all the controller node does apart from transport, and the in-process runner uses
the very same object, so a ROS run and an offline run differ only in how the numbers travel.

- Parameter changes are atomic: `set_parameters` validates the whole candidate set (ranges,
  the law name, the reachability of the task, the stability of the TDE gain) and either
  applies all of it from the next step on or raises and changes nothing.
- A law switch is bumpless: the new law is `reset` from the measured state, the previous
  measurement and the torque applied over the last period, at the next step.
- The torque is saturated per joint at `effort_limit` and moved at most `effort_rate_limit`
  from the last command (core/safety.py); the law is told what was really applied (so TDE does
  not wind up), and saturated steps are counted.
- The guard (`safety.*`, core/safety.py) stops a law that runs away: on a breach the step
  commands zero, `breach` says why, and every later step commands zero until `activate`.
- Activation (`activate`, and the first step of a new controller) starts the law bumplessly from
  the measured state and the reference source (`reference.source`, core/reference.py) from the
  measured tip: task time runs from the first state commanded after it. The poses the source
  will ask for (a hold pose, an approach) are checked then (joint limits, the laws' stability):
  one that fails is a breach too, before any torque.
- A parameter change while running continues the reference in use (reference.continue_source):
  x_d never jumps.
- The measured force goes through the F/T chain (`ft.*`, `wrench.frame`, core/force_sensor.py)
  before the law reads it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from imcic_ros.core.arm import ArmModel, Pair, Vec2, pair
from imcic_ros.core.force_sensor import ForceSensorChain
from imcic_ros.core.impedance import Impedance
from imcic_ros.core.laws import LAWS, ArmState, ControlLaw, LawConfig, law_class
from imcic_ros.core.laws.base import elapsed
from imcic_ros.core.memo import memoized
from imcic_ros.core.parameters import CONTROLLER_NODE, defaults, merge
from imcic_ros.core.parameters.safety import WHILE_INACTIVE
from imcic_ros.core.prepared import PreparedCheck, Stages, complete, guarded
from imcic_ros.core.reference import ReferenceSource, TargetReference, continue_source, reference_source
from imcic_ros.core.safety import (
    Breach,
    Guard,
    Limits,
    PoseCheck,
    inertia_range,
    joint_limit_violation,
    limited,
    segment,
)
from imcic_ros.core.trajectory import MinimumJerkTrajectory, ReferencePoint
from imcic_ros.errors import ImcicError, ParameterError

__all__ = ["ZERO", "ControlOutput", "ImpedanceController", "Settings", "operational_inertia_range"]


def task_path(trajectory: MinimumJerkTrajectory, samples: int = 400) -> np.ndarray:
    """x_d at `samples` instants along the task, m: (samples, 2)."""
    t = np.linspace(trajectory.times[0], trajectory.times[-1], samples)
    return trajectory.sample(t)[0]


def _knots(trajectory: MinimumJerkTrajectory) -> tuple[tuple[float, float, float], ...]:
    return tuple((float(t), float(p[0]), float(p[1])) for t, p in zip(trajectory.times, trajectory.points))


@memoized(maxsize=32)
def _task_joints_cached(
    lengths: tuple[float, float], knots: tuple[tuple[float, float, float], ...]
) -> tuple[np.ndarray, np.ndarray]:
    """(x_d (400, 2) m, q (400, 2) rad) along the task, by inverse kinematics (q2 > 0)."""
    model = ArmModel(lengths, (1.0, 1.0), 0.0, 0.0)
    traj = MinimumJerkTrajectory([k[0] for k in knots], [k[1] for k in knots], [k[2] for k in knots])
    xd = task_path(traj)
    q = np.array([model.inverse_kinematics(p) for p in xd])
    xd.flags.writeable = q.flags.writeable = False
    return xd, q


@memoized(maxsize=32)
def _min_inertia_cached(
    lengths: tuple[float, float],
    masses: tuple[float, float],
    gravity: float,
    knots: tuple[tuple[float, float, float], ...],
) -> tuple[float, float]:
    model = ArmModel(lengths, masses, 0.0, gravity)
    _, q = _task_joints_cached(lengths, knots)
    return inertia_range(model, q)


def operational_inertia_range(model: ArmModel, trajectory: MinimumJerkTrajectory) -> tuple[float, float]:
    """(smallest, largest) eigenvalue of M_x = J⁻ᵀ M J⁻¹ along the task (q2 > 0 branch), kg."""
    return _min_inertia_cached(model.link_lengths, model.link_masses, model.gravity, _knots(trajectory))


def _check_task_joints(model: ArmModel, trajectory: MinimumJerkTrajectory, lower: Pair, upper: Pair) -> None:
    """ParameterError naming the first point of the task whose joints leave the limits."""
    where = joint_limit_violation(*_task_joints_cached(model.link_lengths, _knots(trajectory)), lower, upper)
    if where is not None:
        raise ParameterError(f"trajectory: the task {where}: move the knots or widen joint_limits.lower/upper")


@dataclass(frozen=True)
class Settings:
    """A validated, consistent controller parameter set and what is built from it."""

    values: Mapping[str, Any]
    law_name: str
    law_config: LawConfig
    trajectory: MinimumJerkTrajectory
    limits: Limits
    state_timeout: float
    force_chain: ForceSensorChain
    poses: PoseCheck

    @classmethod
    def from_parameters(cls, values: Mapping[str, Any]) -> Settings:
        """Build and check everything; raises ParameterError (or a subclass) on any problem,
        also where values inside their ranges break the arithmetic of a check
        (core/prepared.py's `arithmetic_refused`)."""
        return complete(cls.stages(values))

    @classmethod
    def stages(cls, values: Mapping[str, Any]) -> Stages[Settings]:
        """`from_parameters` in stages (core/prepared.py), each a fraction of a period."""
        return guarded(cls._build(dict(values)))

    @classmethod
    def _build(cls, v: dict[str, Any]) -> Stages[Settings]:
        model = ArmModel(tuple(v["model.link_lengths"]), tuple(v["model.link_masses"]), 0.0, v["model.gravity"])
        trajectory = MinimumJerkTrajectory(v["trajectory.times"], v["trajectory.x"], v["trajectory.y"])
        try:
            trajectory.check_reachable(model)
        except ImcicError as err:
            raise ParameterError(f"trajectory: {err}") from err
        impedance = Impedance(v["impedance.mass"], v["impedance.damping"], v["impedance.stiffness"])
        config = LawConfig(
            impedance=impedance,
            model=model,
            period=v["control_period"],
            operational_inertia=operational_inertia_range(model, trajectory),
            gains={spec.name: v[spec.name] for law in LAWS.values() for spec in law.parameters},
        )
        cls_ = law_class(v["law"])
        yield

        def stable(inertia: tuple[float, float]) -> None:
            # Every law's check runs, not only the selected one's: a set that would make a later
            # switch impossible (an unstable tde.mbar while running pb_ic) is refused now, when
            # the person who typed it is looking.
            at = config.at_inertia(inertia)
            for law in LAWS.values():
                law.check(at)

        stable(config.operational_inertia)  # along the task
        yield
        lower, upper = pair(v["joint_limits.lower"]), pair(v["joint_limits.upper"])
        if not (lower[0] < upper[0] and lower[1] < upper[1]):
            raise ParameterError(
                f"joint_limits.lower {list(lower)} must lie below joint_limits.upper {list(upper)} rad"
            )
        _check_task_joints(model, trajectory, lower, upper)
        reference_source(v, trajectory, model)  # an unknown source is refused here
        chain = ForceSensorChain(
            v["ft.offset"], v["wrench.frame"], float(v["ft.filter_cutoff"]), float(v["control_period"]),
            int(v["ft.tare_samples"]),
        )
        poses = PoseCheck(model, lower, upper, stable)
        limits = Limits.from_values(v)
        return cls(v, cls_.name, config, trajectory, limits, float(v["state_timeout"]), chain, poses)

    def check_start(self, source: ReferenceSource) -> None:
        """Raise (WorkspaceError, UnstableGainError) unless the poses that a just-started
        `source` will ask for before the task's own path (a hold pose and the stop to it, an
        approach) are inside the joint limits and the laws' stability range."""
        opening = source.opening()
        if opening is not None:
            move, what = opening
            self.poses.check(segment(move.p0, move.p1), what)


class ControlOutput(NamedTuple):
    """What one step produces: the torque to apply (N·m, after the limits), the reference in
    use, whether τ was saturated, and the guard's breach when this step stopped the law."""

    tau: Pair
    reference: ReferencePoint
    saturated: bool
    breach: Breach | None = None


ZERO: Pair = (0.0, 0.0)


class ImpedanceController:
    """Runs the law selected by the `law` parameter on each measurement."""

    #: What a node changes only while this controller is inactive.
    while_inactive: frozenset[str] = WHILE_INACTIVE

    #: The command of no torque, [0, 0] N·m.
    zero: Pair = ZERO

    def __init__(self, values: Mapping[str, Any] | None = None) -> None:
        self.settings = Settings.from_parameters(merge(CONTROLLER_NODE, defaults(CONTROLLER_NODE), values or {}))
        if self.settings.values["task.space"] != "planar":
            raise ParameterError(
                f"task.space {self.settings.values['task.space']} needs a URDF arm (robot_description or "
                "robot_description_file); the paper's arm is planar"
            )
        self.law: ControlLaw = law_class(self.settings.law_name)(self.settings.law_config)
        self._needs_reset = True
        self.force = self.settings.force_chain
        self.reference: ReferenceSource = self._new_reference(self.settings)
        self.prev_state: ArmState | None = None
        self.last_state: ArmState | None = None  # the one before prev_state, for live_sigma
        self.tau_prev: Pair = (0.0, 0.0)
        self.guard = Guard(self.settings.values)
        #: Why the guard stopped the law (None while it runs): zero torque until `activate`.
        self.breach: Breach | None = None
        self._ref_t: float | None = None  # state time of the last reference in use, s
        self.steps = 0
        self.saturated_steps = 0
        self.faults = 0
        self._prepared = PreparedCheck(
            lambda changes: Settings.stages(merge(CONTROLLER_NODE, self.settings.values, changes))
        )

    @property
    def values(self) -> Mapping[str, Any]:
        return self.settings.values

    def check_parameters(self, changes: Mapping[str, Any]) -> Settings:
        """The settings that `changes` would give; raises ParameterError and changes nothing."""
        return self._prepared(self.settings, changes)

    def prepare(self, changes: Mapping[str, Any]) -> None:
        """Check `changes` now and keep the settings they give for a `check_parameters` of the
        same changes over the same settings (core/prepared.py)."""
        complete(self.prepare_stages(changes))

    def prepare_stages(self, changes: Mapping[str, Any]) -> Stages[None]:
        """`prepare` one stage per `next`, each a fraction of a period (between two steps)."""
        return self._prepared.stages(self.settings, changes)

    def set_parameters(self, changes: Mapping[str, Any]) -> None:
        """Apply `changes` atomically from the next step; raises ParameterError and changes nothing."""
        self.apply(self.check_parameters(changes))

    def apply(self, new: Settings) -> None:
        """Switch to already-checked settings (see `check_parameters`). The reference goes on
        from the reference in use (`reference.continue_source`: a new source or new knots start
        from its position, velocity and acceleration), or starts from the measured tip at the
        next step before the first; raises (and changes nothing) when the poses a new source
        would start with are refused (`Settings.check_start`)."""
        old = self.settings
        reference = continue_source(self.reference, self._new_reference(new), self._ref_t, new.check_start)
        if new.law_name != old.law_name:
            self.law = law_class(new.law_name)(new.law_config)
            self._needs_reset = True
        else:
            self.law.configure(new.law_config)
        self.force = self.force.continued_by(new.force_chain)
        self.reference = reference
        self.guard.configure(new.values)
        self.settings = new

    @staticmethod
    def _new_reference(settings: Settings) -> ReferenceSource:
        return reference_source(settings.values, settings.trajectory, settings.law_config.planar_model)

    def activate(self) -> None:
        """Start afresh at the next step (`reset`): the law bumplessly from the measured state
        and zero torque (what an inactive controller commands), the reference source from the
        measured tip, task time from that step's stamp."""
        self.reset()

    def set_target(self, p: Pair, t: float | None = None) -> float:
        """A new `~/target` (m, base frame) for `reference.source` target, from state time t (s;
        the last state's when None); returns the move's duration. Raises ParameterError when
        the source is another, WorkspaceError for a point out of reach or a move that needs a
        joint beyond `joint_limits`, UnstableGainError where the laws are not stable; changes
        nothing then."""
        ref = self.reference
        if not isinstance(ref, TargetReference):
            raise ParameterError(
                "a target is followed only with reference.source target, not "
                f"{self.settings.values['reference.source']}"
            )
        when = t if t is not None else (self.prev_state.t if self.prev_state is not None else None)
        if when is None or not ref.started:
            raise ParameterError("a target is taken once the controller has commanded a state (it is not active yet)")
        move = ref.plan(p, when)
        what = f"the move to the target ({move.p1[0]:.4f}, {move.p1[1]:.4f}) m"
        self.settings.poses.check(segment(move.p0, move.p1), what)
        return ref.follow(move, when)

    def task_time(self, t: float) -> float:
        """Seconds of the task at state time t (before the first step: t itself)."""
        return self.reference.task_time(t) if self.reference.started else t

    def reset(self) -> None:
        """Forget the past: the next step starts the law afresh, as at start-up, and the
        reference source anew from the measured tip (task time from that step)."""
        self.prev_state = None
        self.tau_prev = (0.0, 0.0)
        self._needs_reset = True
        self.force.reset()
        self.reference = self._new_reference(self.settings)
        self._ref_t = None
        self.guard.reset()
        self.breach = None

    def resync(self, tau_applied: Sequence[float]) -> None:
        """The arm was not driven by this controller's last commands (it stalled, and the
        simulator applied `tau_applied`, N·m, over the last period, e.g. zero torque): the next
        step starts the law bumplessly from the measured state and the torque really applied,
        as a law switch does, instead of continuing an internal state the arm never felt (the
        measurements before the gap are not taken as the previous one)."""
        self.prev_state = None
        self.tau_prev = (float(tau_applied[0]), float(tau_applied[1]))
        self._needs_reset = True
        self.guard.reset()

    def step(self, state: ArmState) -> ControlOutput:
        """τ_k for the measurement at step k."""
        s = self.settings
        if self._needs_reset:
            self.law.reset(state, self.tau_prev, self.prev_state)
            self._needs_reset = False
        if not self.reference.started:
            self.reference.start(state.t, pair(state.x), pair(state.dx))
            try:
                s.check_start(self.reference)
            except ImcicError as err:
                self.breach = Breach("reference", math.nan, math.nan, state.t, str(err))
        ref = self.reference(state.t)
        self._ref_t = state.t
        if self.breach is not None:
            return self._commanded(state, ControlOutput(ZERO, ref, False, self.breach))
        t0, t1 = self.law.update(state, ref)
        if not (math.isfinite(t0) and math.isfinite(t1)):
            # A law can only produce this at a kinematic singularity; send zero at once (a stop
            # is not rate limited) and start the law again from the next measurement.
            self.faults += 1
            self._needs_reset = True
            return self._commanded(state, ControlOutput(ZERO, ref, False, None))
        dt = elapsed(s.law_config, state.t, self.prev_state.t if self.prev_state is not None else None)
        out, saturated, breach = limited(s.limits, self.guard, self.law.applied, state.t, state.x, state.dx, ref.x,
                                         (t0, t1), self.tau_prev, dt, s.law_config.period)
        self.saturated_steps += saturated
        tau: Pair = ZERO if breach is not None else (out[0], out[1])
        if breach is not None:
            self.breach = breach
        return self._commanded(state, ControlOutput(tau, ref, saturated, breach))

    def _commanded(self, state: ArmState, out: ControlOutput) -> ControlOutput:
        self.last_state = self.prev_state
        self.prev_state = state
        self.tau_prev = out.tau
        self.steps += 1
        return out

    def live_sigma(self, state: ArmState, ref: ReferencePoint) -> Vec2:
        """σ of eq. (46) at the step just taken, with ẍ ≈ (ẋ_k − ẋ_{k−1})/Δt: what the
        controller can know at step k (the analysis of a recorded run uses central differences)."""
        prev = self.last_state
        if prev is None:
            ddx = (0.0, 0.0)
        else:
            dt = state.t - prev.t
            dt = dt if dt > 0.0 and math.isfinite(dt) else self.settings.law_config.period
            ddx = ((state.dx[0] - prev.dx[0]) / dt, (state.dx[1] - prev.dx[1]) / dt)
        # impedance_error's arithmetic on floats, axis by axis, in the same order (the same
        # bits: test_controller), without numpy's cost on 2-vectors (~25 µs a step).
        imp = self.settings.law_config.impedance
        x, dx, f = state.x, state.dx, state.f_ext
        sigma = [
            float(imp.mass[i]) * (float(ref.ddx[i]) - ddx[i])
            + float(imp.damping[i]) * (float(ref.dx[i]) - float(dx[i]))
            + float(imp.stiffness[i]) * (float(ref.x[i]) - float(x[i]))
            - float(f[i])
            for i in (0, 1)
        ]
        return np.array(sigma)

    def measure(self, t: float, q: Vec2 | Pair, dq: Vec2 | Pair, f_ext: Vec2 | Pair) -> ArmState:
        """The ArmState of a joint measurement, through the controller's kinematics; the
        measured force `f_ext` (N, in the sensor's frame) goes through the F/T chain first."""
        qp = (float(q[0]), float(q[1]))
        f = self.force((float(f_ext[0]), float(f_ext[1])), qp)
        return ArmState.measure(self.settings.law_config.planar_model, t, q, dq, f)
