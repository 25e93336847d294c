r"""The hybrid full-order simulation loop: controller, engine, touchdowns, impacts, pushes, failures.

Each control tick (period ``control_period``, zero-order hold) the supervisor hook runs, a due
push is applied, the controller computes (τ, τ_ankle) for the current step's reference, the
tick is logged, failures are checked, and the physics engine (:mod:`phasewalk.sim.engine`:
``physics.engine``, the Pinocchio engine's RK4 on the stance-constrained dynamics or MuJoCo)
integrates to the next tick. When the swing foot touches down first (the Pinocchio engine
locates the guard's crossing to ``touchdown_tolerance``; MuJoCo reports the sole's first
contact), the engine applies its impact (Δ_f, or MuJoCo's own contact), the stance foot swaps,
the reference moves to step k+1 and a new control tick starts at T_k (then the tick grid
resumes). The run ends after the last planned touchdown, at ``duration``, or at the first
failure; a failed run still returns everything up to it. The loop knows nothing of the engine
but its interface.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from phasewalk.control import (
    MARGIN_NAMES,
    ContactLimits,
    ContactMargins,
    Controller,
    ImpactRecord,
    QPSolution,
)
from phasewalk.exceptions import ControlError, SimulationError, UnreachableError
from phasewalk.model.biped import Biped, load_biped
from phasewalk.model.impact_checks import check_impact
from phasewalk.model.layout import PITCH, ROLL, BipedFrame
from phasewalk.planner.keyframes import Plan, StepPlan
from phasewalk.problem import ContactModel, Problem, Stance
from phasewalk.sim.engine import GUARD_ARM, Engine, Landing, make_engine
from phasewalk.sim.events import FailureLimits, OutputResetMap, output_state
from phasewalk.sim.push import apply_push, push_due
from phasewalk.sim.reference import Retarget, StepReference, Supervisor, TickState
from phasewalk.sim.result import Event, EventKind, Outcome, SimResult, TickLog

__all__ = ["GUARD_ARM", "TorquePolicy", "initial_state", "make_engine", "simulate"]

_LOG = logging.getLogger(__name__)
_VIOLATION_TEXT = {"friction": "foot slips (friction cone violated)",
                   "normal_force": "negative normal force",
                   "cop_x": "foot tips (centre of pressure outside the sole, x)",
                   "cop_y": "foot tips (centre of pressure outside the sole, y)",
                   "yaw": "foot yaws (yaw friction exceeded)"}


class TorquePolicy(Protocol):
    """A controller: (stance, q, v, p, ṗ, p̈) → :class:`~phasewalk.control.QPSolution`."""

    def __call__(self, stance: Stance, q: np.ndarray, v: np.ndarray, p: np.ndarray,
                 dp: np.ndarray, ddp: np.ndarray) -> QPSolution:
        """Inputs for one tick (raises ControlError on failure)."""
        ...


def initial_state(biped: Biped, problem: Problem, plan: Plan, reference: StepReference
                  ) -> tuple[np.ndarray, np.ndarray]:
    """(q, v) at t = t_start: IK of the nominal outputs plus the problem's initial error.

    The hip position and velocity get ``initial_error`` (p_H(0) + δ − p_CoM(0), ṗ_H(0) − ṗ_CoM(0),
    δ the reference's CoM offset, i.e. the error of the hip about its reference);
    the other outputs are at their nominal; the stance ankle is at the first foothold.

    Raises:
        SimulationError: If that state is out of the legs' reach or joint limits.
    """
    first = plan.steps[0]
    p, dp, _ = reference(first, first.t_start)
    p[:3] += np.asarray(problem.initial_error.position)
    dp[:3] += np.asarray(problem.initial_error.velocity)
    try:
        return biped.solve_inverse_kinematics(first.stance, p, dp, np.asarray(first.foot))
    except UnreachableError as e:
        raise SimulationError(f"initial state with initial_error {problem.initial_error} "
                              f"is unreachable: {e}") from None


@dataclass(slots=True)
class _State:
    t: float
    q: np.ndarray
    v: np.ndarray
    index: int
    stance: Stance
    steps_taken: int = 0


def simulate(problem: Problem, nominal: Any, *, plan: Plan | None = None,
             biped: Biped | None = None, controller: TorquePolicy | None = None,
             supervisor: Supervisor | None = None, duration: float | None = None,
             limits: FailureLimits | None = None, engine: Engine | None = None) -> SimResult:
    """Simulate the hybrid full-order biped tracking ``nominal``.

    Args:
        problem: Control, initial-error, push and simulation settings.
        nominal: A ``trajectory.NominalTrajectory`` or any reference accepted by
            :func:`~phasewalk.sim.reference.outputs_function`.
        plan: The plan giving the step windows and footholds; default ``nominal.plan``.
        biped: The robot; default the problem's.
        controller: The torque policy; default :class:`~phasewalk.control.Controller` with
            ``problem.control``.
        supervisor: Per-tick hook (re-planning); default none.
        duration: Simulated time from the plan's start [s]; default until the last landing.
        limits: Failure thresholds; default :class:`FailureLimits`.
        engine: The physics engine; default :func:`make_engine` of the problem.

    Raises:
        SimulationError: If there is no plan or the initial state is unreachable.
    """
    plan = plan if plan is not None else getattr(nominal, "plan", None)
    if plan is None:
        raise SimulationError("simulate needs a plan (pass plan= or a NominalTrajectory)")
    biped = biped if biped is not None else load_biped(problem.urdf_path())
    policy = controller if controller is not None else Controller(biped, problem.control)
    engine = engine if engine is not None else make_engine(problem, biped, plan)
    return _Run(problem, plan, StepReference(nominal, plan), biped, policy, supervisor,
                duration, limits if limits is not None else FailureLimits(), engine).run()


class _Run:
    """The state and bookkeeping of one simulation."""

    def __init__(self, problem: Problem, plan: Plan, reference: StepReference, biped: Biped,
                 policy: TorquePolicy, supervisor: Supervisor | None, duration: float | None,
                 limits: FailureLimits, engine: Engine) -> None:
        self.problem, self.plan, self.reference, self.biped = problem, plan, reference, biped
        self.policy, self.supervisor, self.limits = policy, supervisor, limits
        self.sim = problem.simulation
        self.enforced = problem.control.contact_model is ContactModel.ENFORCED
        self.contact = ContactLimits.from_foot(biped.foot, problem.control.friction)
        self.margins = ContactMargins(self.contact)
        self.engine = engine
        self.last_touchdown = -np.inf
        self.t_stop = plan.t_start + duration if duration is not None else np.inf
        self.log = TickLog()
        self.events: list[Event] = []
        self.impacts: list[ImpactRecord] = []
        self.reset_data: list[tuple[float, StepPlan, StepPlan, np.ndarray, StepReference]] = []
        self.violated = dict.fromkeys(MARGIN_NAMES, False)
        self.any_violated = False
        self.push_pending = problem.push is not None
        self.fused: list[Any] = [False, False]
        """Per stance (left, right): the policy's ``tick_at`` if its QP evaluates references
        itself, None if not, False until asked."""
        self.lower = (biped.joint_lower - limits.joint_tolerance).tolist()
        self.upper = (biped.joint_upper + limits.joint_tolerance).tolist()
        self.transfer = getattr(policy, "load_transfer", None)
        cols = self.log.columns
        self._cols = tuple(cols[name] for name in ("q", "v", "y", "dy", "p_ref", "force",
                                                   "ground_moment", "active"))
        self._tau_force = slice(cols["tau"].start, cols["command_force"].stop)
        self._margin_cols = slice(cols["margins"].start, cols["command_margins"].stop)
        if self._tau_force.stop - self._tau_force.start != 12 or \
                self._margin_cols.stop - self._margin_cols.start != 10:
            raise SimulationError("TickLog columns: tau and command_force, margins and "
                                  "command_margins must be adjacent")

    def run(self) -> SimResult:
        wall = time.perf_counter()
        first = self.plan.steps[0]
        q, v = initial_state(self.biped, self.problem, self.plan, self.reference)
        self.engine.reset(first.t_start, q, v, first.stance, np.asarray(first.foot))
        st = _State(first.t_start, q, v, 0, first.stance)
        outcome = self._loop(st)
        return self._result(outcome, time.perf_counter() - wall)

    def _loop(self, st: _State) -> Outcome:
        period, h = self.sim.control_period, self.sim.sim_step
        grid = st.t
        while True:
            step = self.plan.steps[st.index]
            if st.t >= self.t_stop - 1e-12:
                return Outcome(True, "", st.t, st.steps_taken)
            if st.t > step.t_end + self.sim.max_step_overrun:
                return self._fail(st, f"no touchdown within max_step_overrun = "
                                  f"{self.sim.max_step_overrun:g} s of zeta_{step.index}")
            self._supervise(st)
            step = self.plan.steps[st.index]
            self._maybe_push(st)
            fused = self._fused_tick(step, st.stance)
            if fused is None:
                p, dp, ddp = self.reference(step, st.t)
            t0 = time.perf_counter()
            if self.transfer is not None:
                self.transfer(st.stance, st.t - self.last_touchdown)
            try:
                if fused is None:
                    sol = self.policy(st.stance, st.q, st.v, p, dp, ddp)
                else:  # references, QP data and solve in one native call (timed as one)
                    sol, p, dp, ddp = fused(st.stance, st.q, st.v, st.t,
                                            self.reference.parameters(step.index),
                                            step.t_start, step.t_end)
            except ControlError as e:
                self.events.append(Event(st.t, EventKind.SOLVER_FAILURE, str(e), step.index))
                return self._fail(st, f"solver failure: {e.status}")
            solve_time = time.perf_counter() - t0
            tau, tau_ankle = np.array(sol.tau, float), np.array(sol.tau_ankle, float)
            force, moment = self.engine.ground_wrench(tau, tau_ankle)
            margins = self.margins(np.asarray(moment, float).tolist(),
                                   np.asarray(force, float).tolist())
            commanded = self.margins(tau_ankle.tolist(), np.asarray(sol.force, float).tolist())
            self._record(st, step, sol, p, tau, tau_ankle, force, moment, margins + commanded,
                         solve_time)
            reason = self._failure(st, step, margins)
            if reason:
                return self._fail(st, reason)
            while grid <= st.t + 1e-12:
                grid += period
            touched = self._integrate(st, step, tau, tau_ankle, min(grid, self.t_stop), h)
            if touched and st.index >= len(self.plan.steps):
                st.index = len(self.plan.steps) - 1
                return Outcome(True, "", st.t, st.steps_taken)

    def _fused_tick(self, step: StepPlan, stance: Stance) -> Any:
        """The policy's ``tick_at`` when it evaluates this step's references itself (a
        one-call tick on a step-parametrized reference), else None."""
        side = 0 if stance is Stance.LEFT else 1
        tick_at = self.fused[side]
        if tick_at is False:  # not decided yet for this stance
            tick_at = getattr(self.policy, "tick_at", None)
            qp = getattr(self.policy, "qp", None)
            if tick_at is not None and (qp is None or not hasattr(qp(stance), "solve_at")):
                tick_at = None
            self.fused[side] = tick_at
        if tick_at is None or self.reference.parameters(step.index) is None:
            return None
        return tick_at

    def _integrate(self, st: _State, step: StepPlan, tau: np.ndarray, tau_ankle: np.ndarray,
                   until: float, h: float) -> bool:
        """The engine to ``until``; True if a touchdown ended the interval early."""
        terrain = self._landing_foot(st.index)[2]
        touched = self.engine.advance(tau, tau_ankle, until, terrain)
        st.t, st.q, st.v = self.engine.t, self.engine.q, self.engine.v
        if touched:
            self._touchdown(st, step)
        return touched

    def _touchdown(self, st: _State, step: StepPlan) -> None:
        landing = st.stance.other
        old_anchor = np.array(self.engine.anchor, dtype=float)
        hit = self.engine.land()
        self.last_touchdown = st.t
        st.steps_taken += 1
        v_plus, impulse = hit.v_plus, hit.impulse
        self.events.append(Event(st.t, EventKind.TOUCHDOWN,
                                 f"step {step.index}: {landing.value} foot lands "
                                 f"{st.t - step.t_end:+.4f} s from zeta_{step.index}",
                                 step.index, {"time_error": st.t - step.t_end,
                                              "impulse_z": float(impulse[2]),
                                              "touchdown_vz": float(self._ankle_vz(hit, landing)),
                                              }))
        if self.engine.rigid_contact:  # the impact map's impulse: is it physical?
            check = check_impact(self.biped, landing, st.q, v_plus, impulse,
                                 self.problem.control.friction)
            for key, text, value in check.violations():
                self.events.append(Event(st.t, EventKind.CONTACT_VIOLATION,
                                         f"step {step.index}: {text}", step.index, {key: value}))
        if st.index + 1 < len(self.plan.steps):
            nxt = self.plan.steps[st.index + 1]
            p, dp, _ = self.reference(step, st.t)
            p2, dp2, _ = self.reference(nxt, st.t)
            x_minus = output_state(self.biped, st.stance, st.q, hit.v_minus, p, dp)
            x_plus = output_state(self.biped, landing, st.q, v_plus, p2, dp2)
            self.impacts.append(ImpactRecord(step.index, st.t, step.t_end, x_minus, x_plus))
            self.reset_data.append((st.t, step, nxt, old_anchor, self.reference))
        st.v = self.engine.v
        st.stance = landing
        st.index += 1

    def _ankle_vz(self, hit: Landing, landing: Stance) -> float:
        """Vertical velocity of the landing ankle just before the touchdown [m/s]."""
        _, _, jac, _ = self.biped.frame_kinematics(BipedFrame.ankle(landing))(
            self.engine.q, hit.v_minus)
        return float((np.asarray(jac)[2] @ hit.v_minus))

    def _landing_foot(self, index: int) -> tuple[float, float, float]:
        steps = self.plan.steps
        return steps[index + 1].foot if index + 1 < len(steps) else self.plan.next_foot

    def _supervise(self, st: _State) -> None:
        if self.supervisor is None:
            return
        reply = self.supervisor(TickState(st.t, st.q.copy(), st.v.copy(),
                                          self.plan.steps[st.index].index, st.stance))
        if not isinstance(reply, Retarget):
            return
        k = self.plan.steps[st.index].index
        self.plan = reply.plan
        self.reference = StepReference(reply.reference, reply.plan)
        matches = [i for i, s in enumerate(self.plan.steps) if s.index == k]
        st.index = matches[0] if matches else self.plan.steps.index(self.plan.step_at(st.t))
        self.events.append(Event(st.t, EventKind.REPLAN, reply.text, k, dict(reply.data or {})))

    def _maybe_push(self, st: _State) -> None:
        push = self.problem.push
        if not self.push_pending or push is None:
            return
        com_x = float(st.q[0] + self.reference.com_offset[0])  # the CoM estimate p_H + δ
        if not push_due(push, st.t, com_x):
            return
        self.push_pending = False
        st.v = apply_push(self.biped, st.stance, st.q, st.v, np.asarray(push.delta_velocity))
        self.engine.set_velocity(st.v)
        self.events.append(Event(st.t, EventKind.PUSH, f"push {push.delta_velocity} m/s at "
                                 f"x = {com_x:.3f} m", self.plan.steps[st.index].index,
                                 {"dx": push.delta_velocity[0], "dy": push.delta_velocity[1],
                                  "dz": push.delta_velocity[2]}))

    def _record(self, st: _State, step: StepPlan, sol: QPSolution, p: np.ndarray,
                tau: np.ndarray, tau_ankle: np.ndarray, force: np.ndarray, moment: np.ndarray,
                margins: tuple[float, ...], solve_time: float) -> None:
        """One row of the tick log (see :data:`~phasewalk.sim.result.TICK_COLUMNS`):
        ``margins`` are the ground's five then the command's five."""
        row = self.log.row()
        c_q, c_v, c_y, c_dy, c_p, c_force, c_moment, c_active = self._cols
        row[0], row[1], row[2] = st.t, step.index, 0 if st.stance is Stance.LEFT else 1
        row[c_q] = st.q
        row[c_v] = st.v
        row[c_y] = sol.y
        row[c_dy] = sol.dy
        row[c_p] = p
        tau_force = row[self._tau_force]
        tau_force[:6] = tau
        tau_force[6:9] = tau_ankle
        tau_force[9:] = sol.force
        row[c_force] = force
        row[self._margin_cols] = margins
        row[c_moment] = moment
        row[c_moment.stop] = solve_time  # solve_time, then bundle
        row[c_moment.stop + 1] = -1.0
        row[c_active] = sol.active
        row[c_active.stop] = sol.residual

    def _failure(self, st: _State, step: StepPlan, margins: tuple[float, ...]) -> str:
        q = st.q.tolist()
        if q[2] - step.foot[2] < self.limits.min_hip_height:
            return f"hip too low ({q[2] - step.foot[2]:.3f} m above the foothold)"
        if abs(q[ROLL]) > self.limits.max_trunk_tilt or abs(q[PITCH]) > self.limits.max_trunk_tilt:
            return "trunk tilted past its limit"
        outside = [j for j, (x, lo, hi) in enumerate(zip(q[6:], self.lower, self.upper,
                                                          strict=True)) if x < lo or x > hi]
        if outside:
            names = [self.biped.model.names[j + 2] for j in outside]
            return f"joint limit exceeded: {', '.join(names)}"
        if not self.engine.rigid_contact:
            return self.engine.failure()
        tol = self.limits.contact_tolerance
        if margins[1] < -tol:
            return _VIOLATION_TEXT["normal_force"]
        if min(margins) >= -tol and not self.any_violated:  # nothing to report or clear
            return ""
        for name, m in zip(MARGIN_NAMES, margins, strict=True):
            bad_now = m < -tol
            if bad_now and self.enforced:
                return _VIOLATION_TEXT[name]
            if bad_now and not self.violated[name]:
                self.events.append(Event(st.t, EventKind.CONTACT_VIOLATION,
                                         f"{_VIOLATION_TEXT[name]} (margin {m:.4g})",
                                         step.index, {name: float(m)}))
            self.violated[name] = bad_now
        self.any_violated = any(self.violated.values())
        return ""

    def _fail(self, st: _State, reason: str) -> Outcome:
        _LOG.info("simulation failed at t = %.4f s: %s", st.t, reason)
        self.events.append(Event(st.t, EventKind.FAILURE, reason,
                                 self.plan.steps[min(st.index, len(self.plan.steps) - 1)].index))
        return Outcome(False, reason, st.t, st.steps_taken)

    def _result(self, outcome: Outcome, wall: float) -> SimResult:
        arrays = self.log.freeze()  # (0, width) arrays when no tick ran
        return SimResult(**arrays, events=tuple(self.events), impacts=tuple(self.impacts),
                         outcome=outcome, wall_time=wall, engine=self.engine.name,
                         reset_map=OutputResetMap(self.biped, self.reset_data))
