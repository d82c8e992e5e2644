"""`ArmController`: the controller core on a URDF arm, one `step` per measurement.

The counterpart of `controller.ImpedanceController` for any serial arm (core/robot/arm_settings.py
builds its settings): the controller node runs it when `robot_description` (or `_file`) is set,
and the in-process run of a robot's task (sim/urdf/task_run.py) runs the very same object, so a
lockstep run through the nodes and the in-process run are the same arithmetic.

Per step k, with the model's kinematics at the measured q (`measure`):
- the wrench: the force of the six-axis F/T sensor less its bias `ft.offset`, in the tool frame
  (`wrench.frame` tool, the simulator's) rotated into the base frame by the model's R(q), or
  already in the base frame (`wrench.frame` base): core/force_sensor.py's `WrenchChain`, whose
  `tare` is `~/tare`'s; F_e is the force that the tool exerts on the wall;
- x, ẋ = J q̇, J and J̇q̇: the task's rows of the tool frame's origin (`task.space`); for `pose`
  rows 3:6 the orientation error e_R = log(R R_dᵀ) (rad, base frame) about the reference
  orientation R_d, the tool's orientation at activation, its rate ω and the F/T sensor's moment
  (N·m, base frame) as their F_e: every law runs them as task axes whose reference is 0;
- τ = the law's (imc_tde on the m task axes, τ = Jᵀ F) + the null-space posture's
  N(−K_n (q − q_n) − B_n q̇) through the model's dynamically consistent projector;
- τ clamped per joint to `effort_limit`, then moved at most `effort_rate_limit`·Δt from the last
  command (the law is told what was applied); the guard (`safety.*`) on the position axes.

The reference on the position axes is the planar arm's own (core/reference.py), on 2 or 3
axes; a pose's orientation rows are 0 (its orientation held at R_d). It starts at the first
step after activation from the tool's position and velocity there: `task` the knots, after an
approach to the first knot from a tool that starts away from it or moving (task time from the
approach's end); `hold` the tool's position, where a moving tool comes to rest
(real_arm.launch.py starts with it); `target` that hold until a `set_target`, then a
minimum-jerk move to each target from the reference in use (its position, velocity and
acceleration: x_d never jumps), as long as `reference.max_speed` (m/s) allows at its peak. The
move a source opens with (the approach, the stop) must solve by inverse kinematics inside the
joint limits with the law's stability checks holding along it (`ArmSettings.check_move`; at
rest, `check_hold` at the measured joints), else a breach before any torque, with the reason.
`reference.source` is read at each activation (a change while active is refused); a change of
`reference.max_speed` or `.approach_time` while active is the next move's.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from imcic_ros.core.controller import ControlOutput, ImpedanceController
from imcic_ros.core.laws import ArmState, ControlLaw, law_class
from imcic_ros.core.laws.base import elapsed
from imcic_ros.core.moves import QuinticMove, path_distances
from imcic_ros.core.parameters import CONTROLLER_NODE, defaults, specs
from imcic_ros.core.parameters.safety import WHILE_INACTIVE
from imcic_ros.core.prepared import PreparedCheck, Stages, complete
from imcic_ros.core.reference import ReferenceSource, TargetReference, continue_source, reference_source
from imcic_ros.core.robot.arm_settings import ArmSettings
from imcic_ros.core.robot.arm_setup import merge_arm, urdf_source
from imcic_ros.core.robot.urdf_arm import ToolState
from imcic_ros.core.safety import Breach, Guard, limited
from imcic_ros.core.task_space import NullspacePosture, rotation_log
from imcic_ros.core.trajectory import ReferencePoint
from imcic_ros.errors import ImcicError, ParameterError

__all__ = ["ArmController", "controller_for", "read_at_start"]

Vec = NDArray[np.float64]
#: Points of a target move's path that the inverse kinematics and the stability checks take.
MOVE_SAMPLES = 40
#: How near a re-planned move's points must be to the path last checked to be taken as
#: checked, m (`ArmController._covered`).
COVERED_M = 1e-4


class ArmController:
    """Runs the law selected by `law` on each measurement of a URDF arm (see the module)."""

    #: What a node changes only while this controller is inactive: the planar arm's, and the
    #: reference source (a new one starts at the next activation, from the pose there).
    while_inactive: frozenset[str] = WHILE_INACTIVE | {"reference.source"}
    #: x_d's source on the position axes (core/reference.py), anew at each `reset`.
    reference: ReferenceSource
    #: The path (k, 3) last checked since the activation and the settings it was checked under
    #: (`_covered`), None before any.
    _checked: tuple[Vec, dict[str, Any]] | None

    def __init__(self, values: Mapping[str, Any]) -> None:
        merged = merge_arm(specs(CONTROLLER_NODE), defaults(CONTROLLER_NODE), values, CONTROLLER_NODE)
        self.settings = ArmSettings.from_parameters(merged)
        s = self.settings
        self.zero: tuple[float, ...] = (0.0,) * s.dof
        self.law: ControlLaw = law_class(s.law_name)(s.law_config)
        self.guard = Guard(s.values)
        self.force = s.force_chain
        self._prepared = PreparedCheck(self._check)
        self.steps = self.saturated_steps = self.faults = 0
        self._tool: ToolState | None = None
        self._posture: NullspacePosture | None = None
        self.reset()

    @property
    def values(self) -> Mapping[str, Any]:
        return self.settings.values

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The chain's joints, base to tool: what a JointState must name."""
        return self.settings.model.joint_names

    @property
    def wrench_frame(self) -> str:
        """The frame a wrench must be in: `tool_frame` (`wrench.frame` tool) or `base_frame`."""
        model = self.settings.model
        return model.tool_frame if self.settings.values["wrench.frame"] == "tool" else model.base_frame

    @property
    def orientation_reference(self) -> Vec | None:
        """A pose's R_d (3, 3), base frame: the tool's rotation at the first measurement after
        activation (a copy); None before it and on a task without orientation."""
        return None if self._rotation is None else self._rotation.copy()

    @property
    def position_axes(self) -> int:
        """How many coordinates a target has: 2 (x, y) on `planar`, else 3 (x, y, z)."""
        return min(3, self.settings.space.dimension)

    @property
    def axis_names(self) -> tuple[str, ...]:
        """The task's coordinates: ("x", "y"), ("x", "y", "z") or for a pose also ("rx", "ry", "rz")."""
        return ("x", "y", "z", "rx", "ry", "rz")[: self.settings.space.dimension]

    # ---- parameters ---------------------------------------------------------------------
    def check_parameters(self, changes: Mapping[str, Any]) -> ArmSettings:
        """The settings that `changes` would give; raises ParameterError and changes nothing.
        The arm, its task space and the knots are read at start-up."""
        return self._prepared(self.settings, changes)

    def _check(self, changes: Mapping[str, Any]) -> Stages[ArmSettings]:
        merged = merge_arm(specs(CONTROLLER_NODE), self.settings.values, changes, CONTROLLER_NODE)
        changed = [name for name in changes if read_at_start(name) and merged[name] != self.settings.values[name]]
        if changed:
            raise ParameterError(f"{', '.join(changed)}: read at start-up on a URDF arm (restart the controller)")

        return (yield from ArmSettings.stages(merged, previous=self.settings))

    def prepare(self, changes: Mapping[str, Any]) -> None:
        """Check `changes` now for a `check_parameters` of the same changes between two steps."""
        complete(self.prepare_stages(changes))

    def prepare_stages(self, changes: Mapping[str, Any]) -> Stages[None]:
        """`prepare` one stage per `next`, each a fraction of a period (between two steps)."""
        return self._prepared.stages(self.settings, changes)

    def set_parameters(self, changes: Mapping[str, Any]) -> None:
        """Apply `changes` atomically from the next step; raises ParameterError and changes nothing."""
        self.apply(self.check_parameters(changes))

    def apply(self, new: ArmSettings) -> None:
        """Switch to checked settings: a new law starts bumplessly at the next step, the same
        law takes the new gains; the reference and the posture go on."""
        if new.law_name != self.settings.law_name:
            self.law = law_class(new.law_name)(new.law_config)
            self._needs_reset = True
        else:
            self.law.configure(new.law_config)
        self.force = self.force.continued_by(new.force_chain)
        last = self.prev_state
        self.reference = continue_source(self.reference, self._new_reference(new), None if last is None else last.t,
                                         lambda source: self._check_opening(source, last.q, new))  # type: ignore[union-attr]
        self.guard.configure(new.values)
        if self._posture is not None or new.posture is not None:
            held = self._posture.posture if self._posture is not None else new.posture
            self._posture = new.nullspace(held if new.posture is None else new.posture)  # type: ignore[arg-type]
        self.settings = new

    def set_target(self, p: Sequence[float], t: float | None = None) -> float:
        """A new `~/target` p (m, base frame; x, y or x, y, z: `position_axes`) for
        `reference.source` target, from state time t (s; the last state's when None); returns
        the move's duration, s. Raises ParameterError when the source is another or before the
        first step, WorkspaceError (or ParameterError) for a point or a path that the inverse
        kinematics cannot solve inside the joint limits, UnstableGainError where the law's
        stability checks fail along it (`ArmSettings.check_move`); changes nothing then."""
        ref = self.reference
        if not isinstance(ref, TargetReference):
            source = self.settings.values["reference.source"]
            raise ParameterError(f"a target is followed only with reference.source target, not {source}")
        if self.prev_state is None or not ref.started:
            raise ParameterError("a target is taken once the controller has commanded a state (it is not active yet)")
        when = self.prev_state.t if t is None else float(t)
        move = ref.plan(tuple(p), when)
        what = f"the move to the target ({', '.join(f'{v:.4f}' for v in move.p1)}) m"
        self._check_move(move, self.prev_state.q, what)
        return ref.follow(move, when)

    def _new_reference(self, settings: ArmSettings) -> ReferenceSource:
        return reference_source(settings.values, settings.trajectory, None)

    def _check_move(self, move: QuinticMove, q: Sequence[float], what: str,
                    settings: ArmSettings | None = None) -> None:
        """`ArmSettings.check_move` along `move` (MOVE_SAMPLES + 1 points) from the joints q."""
        s = settings or self.settings
        k = self.position_axes
        path = np.zeros((MOVE_SAMPLES + 1, 3))
        path[:, :k] = move.positions(MOVE_SAMPLES)
        if self._covered(path, s):
            return
        rotation = self._rotation if self._rotation is not None else s.model.forward_kinematics(np.array(q))[1]
        s.check_move(path, q, rotation, what)
        self._checked = (path, _but_reference(s.values))

    def _covered(self, path: Vec, settings: ArmSettings) -> bool:
        """Whether the points `path` (k, 3) lie within COVERED_M of the path last checked since
        the activation, under the same settings but the reference's: a move re-planned along it
        (the approach continued at another speed) is then taken without solving it again, as
        the inverse kinematics along it (~20 ms on the Panda) would hold the commands."""
        if self._checked is None:
            return False
        checked, values = self._checked
        if values != _but_reference(settings.values):
            return False
        return bool(np.all(path_distances(path, checked) <= COVERED_M))

    def _check_opening(self, source: ReferenceSource, q: Sequence[float],
                       settings: ArmSettings | None = None) -> None:
        """Raise unless the move `source` opens with (an approach, a stop) is one the arm can
        make from the joints q (rad): `check_hold` at q when it stays put, else `_check_move`."""
        opening = source.opening()
        if opening is None:
            return
        move, what = opening
        if move.p0 != move.p1:
            self._check_move(move, q, what, settings)
            return
        try:
            (settings or self.settings).check_hold(q)
        except ImcicError as err:
            raise type(err)(f"{what}: {err}") from err

    # ---- the run ------------------------------------------------------------------------
    def activate(self) -> None:
        """Start afresh at the next step (`reset`)."""
        self.reset()

    def reset(self) -> None:
        """The next step starts the law afresh, the reference at task time 0 and the posture
        (unless `nullspace.posture` is given) at the measured q."""
        self.prev_state: ArmState | None = None
        self.last_state: ArmState | None = None
        self.tau_prev: tuple[float, ...] = self.zero
        self._needs_reset = True
        self.reference = self._new_reference(self.settings)
        self._posture = None
        self._rotation: Vec | None = None  # a pose's R_d, the tool's rotation at the first step
        self._checked = None
        self.guard.reset()
        self.force.reset()
        self.breach: Breach | None = None

    def resync(self, tau_applied: Sequence[float]) -> None:
        """The arm was not driven by the last commands: start the law again from the measured
        state and the torque `tau_applied` (N·m) really applied."""
        self.prev_state = None
        self.tau_prev = tuple(float(t) for t in tau_applied)
        self._needs_reset = True
        self.guard.reset()

    def task_time(self, t: float) -> float:
        """Seconds of the task at state time t (before the first step: t itself)."""
        return self.reference.task_time(t) if self.reference.started else t

    def measure(self, t: float, q: Sequence[float] | Vec, dq: Sequence[float] | Vec,
                wrench: Sequence[float] | Vec) -> ArmState:
        """The ArmState of a measurement: q (n,) rad, q̇ (n,) rad/s in chain order, the F/T
        sensor's force (wrench[:3], N) in `wrench.frame` (for a pose also its moment about the
        tool's origin, wrench[3:6], N·m); through the model's kinematics."""
        s = self.settings
        qa, dqa = np.asarray(q, dtype=np.float64), np.asarray(dq, dtype=np.float64)
        tool = s.model.tool_state(qa, dqa)
        self._tool = tool
        if s.space.orientation:
            return self._measure_pose(float(t), qa, dqa, tool, wrench)
        f = self.force(wrench, tool.rotation)  # the chain keeps the whole wrench for a tare
        m = s.space.dimension
        return ArmState(float(t), tuple(qa.tolist()), tuple(dqa.tolist()), tuple(f[:m].tolist()),
                        tuple(tool.position[:m].tolist()), tuple(tool.velocity[:m].tolist()),
                        tuple(map(tuple, tool.jacobian[:m].tolist())), tuple(tool.jacobian_dot_qdot[:m].tolist()))

    def _measure_pose(self, t: float, q: Vec, dq: Vec, tool: ToolState, wrench: Sequence[float] | Vec) -> ArmState:
        """`measure` on a pose's six axes: [p; e_R], [v; ω], [F; M], J (6, n), J̇q̇ (6,); the first
        measurement after activation sets R_d (module docstring)."""
        w = np.asarray(wrench, dtype=np.float64)
        if w.shape != (6,):
            raise ParameterError(f"task.space pose needs the F/T sensor's wrench (6,): force and moment, got {w.size}")
        if self._rotation is None:
            self._rotation = tool.rotation.copy()
        w = self.force(w, tool.rotation)
        x = (*tool.position.tolist(), *rotation_log(tool.rotation @ self._rotation.T).tolist())
        return ArmState(t, tuple(q.tolist()), tuple(dq.tolist()), tuple(w.tolist()), x, tuple(tool.velocity.tolist()),
                        tuple(map(tuple, tool.jacobian.tolist())), tuple(tool.jacobian_dot_qdot.tolist()))

    def step(self, state: ArmState) -> ControlOutput:
        """τ_k (n,) for the measurement `state` (the last `measure`'s)."""
        s = self.settings
        if self._needs_reset:
            self.law.reset(state, self.tau_prev, self.prev_state)
            self._needs_reset = False
        if not self.reference.started:
            self._posture = s.nullspace(state.q)
            k = self.position_axes
            self.reference.start(state.t, state.x[:k], state.dx[:k])
            try:
                self._check_opening(self.reference, state.q)
            except ImcicError as err:  # a breach before any torque, as the planar arm's
                self.breach = Breach("reference", math.nan, math.nan, state.t, str(err))
        ref = self._reference(state.t)
        if self.breach is not None:
            return self._commanded(state, ControlOutput(self.zero, ref, False, self.breach))  # type: ignore[arg-type]
        tau = np.array(self.law.update(state, ref))
        if self._posture is not None:
            assert self._tool is not None
            q, dq = np.array(state.q), np.array(state.dq)
            space = s.space.operational_space_from_inverse(s.model.mass_matrix_inverse(q), self._tool.jacobian)
            tau = tau + self._posture.torque(space, q, dq)
        values = tuple(tau.tolist())
        if not all(math.isfinite(v) for v in values):
            self.faults += 1
            self._needs_reset = True
            return self._commanded(state, ControlOutput(self.zero, ref, False, None))  # type: ignore[arg-type]
        dt = elapsed(s.law_config, state.t, self.prev_state.t if self.prev_state is not None else None)
        k = 3  # the guard's position axes (all of planar's and position's)
        out, saturated, breach = limited(s.limits, self.guard, self.law.applied, state.t, state.x[:k], state.dx[:k],
                                         ref.x[:k], values, self.tau_prev, dt, s.law_config.period)
        self.saturated_steps += saturated
        if breach is not None:
            self.breach, out = breach, self.zero
        return self._commanded(state, ControlOutput(out, ref, saturated, breach))  # type: ignore[arg-type]

    def _reference(self, t: float) -> ReferencePoint:
        """x_d, ẋ_d, ẍ_d at state time t (s): the source's on the position axes, and a pose's
        orientation rows at 0."""
        r = self.reference(t)
        still = (0.0,) * (self.settings.space.dimension - self.position_axes)
        if not still:
            return r
        return ReferencePoint(r.x + still, r.dx + still, r.ddx + still)  # type: ignore[arg-type]

    def _commanded(self, state: ArmState, out: ControlOutput) -> ControlOutput:
        """Keep what the next step needs: the last two states and the torque commanded."""
        self.last_state, self.prev_state, self.tau_prev = self.prev_state, state, tuple(out.tau)
        self.steps += 1
        return out

    def live_sigma(self, state: ArmState, ref: ReferencePoint) -> Vec:
        """σ of eq. (46) per task axis at the step just taken, ẍ ≈ (ẋ_k − ẋ_{k−1})/Δt."""
        prev = self.last_state
        m = len(state.x)
        if prev is None:
            ddx = [0.0] * m
        else:
            dt = state.t - prev.t
            dt = dt if dt > 0.0 and math.isfinite(dt) else self.settings.law_config.period
            ddx = [(state.dx[i] - prev.dx[i]) / dt for i in range(m)]
        imp = self.settings.law_config.impedance
        return np.array([
            float(imp.mass[i]) * (float(ref.ddx[i]) - ddx[i]) + float(imp.damping[i]) * (float(ref.dx[i]) - state.dx[i])
            + float(imp.stiffness[i]) * (float(ref.x[i]) - state.x[i]) - state.f_ext[i]
            for i in range(m)
        ])


def _but_reference(values: Mapping[str, Any]) -> dict[str, Any]:
    """`values` less the reference's timing (`reference.*`): what a move's check depends on."""
    return {k: v for k, v in values.items() if not k.startswith("reference.")}


def read_at_start(name: str) -> bool:
    """Whether a URDF arm's core reads the parameter `name` only when it is made: the chain,
    the task space, the model and the knots (a change needs a restart)."""
    return name.startswith(("trajectory.", "task.", "model.")) or name in (
        "robot_description", "robot_description_file", "base_frame", "tool_frame", "locked_joints")


def controller_for(values: Mapping[str, Any]) -> ImpedanceController | ArmController:
    """The controller core of a node's parameters: `ArmController` when `robot_description` or
    `robot_description_file` names a URDF (any `task.space`: a pose reads the wrench's moment
    too), else the paper's planar arm's `ImpedanceController`."""
    if urdf_source(values) is None:
        return ImpedanceController(values)
    return ArmController(values)
