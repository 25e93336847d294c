r"""Algorithm 2's per-step records and the nominal trajectory p(t) of Eq. 20 they make.

:class:`NominalTrajectory` holds the per-step records (:class:`StepRecord`) and one casadi
Function ``outputs``: [t] → [p, dp, ddp], 9-vectors in the order of Eq. 20 (hip xyz [m], trunk
roll/pitch/yaw [rad], swing ankle xyz [m]) for the stance of the step containing t; at exactly
ζ_k it gives step k+1's values, like ``Plan.com``. :func:`phasewalk.trajectory.nominal.generate`
makes them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from phasewalk.exceptions import TrajectoryError
from phasewalk.planner import Plan, StepPlan
from phasewalk.problem import Stance, Trajectory
from phasewalk.trajectory.algorithm2_solver import Touchdown
from phasewalk.trajectory.output_functions import WINDOW_EDGE, step_outputs

__all__ = ["NominalTrajectory", "StepRecord"]


@dataclass(frozen=True, slots=True)
class StepRecord:
    """Algorithm 2's result for one step k (from t_start = ζ_{k−1} to t_end = ζ_k).

    Attributes:
        index: k.
        stance: Stance foot of the step; ``stance.other`` lands at t_end.
        t_start: ζ_{k−1} (or the re-planning time) [s].
        t_end: ζ_k [s].
        t_upright: t_p = t_start + λ (t_end − t_start) [s].
        stance_ankle: p_foot,k [m].
        landing: p_foot,k+1 [m].
        swing_control: 3×7 Bézier control points of p_Sw,k [m].
        trunk_control: 3×6 Bézier control points of p_Tr,k on [t_start, t_upright] [rad].
        touchdown_velocity: ṗ_Sw,k(ζ_k⁻) [m/s].
        target_velocity: ṗ_CoM,k+1(ζ_k), the next step's CoM velocity after the switch [m/s].
        post_velocity: (ṽ_H, ṽ_Tr, ṽ_Sw) = J_r(θ⁺) θ̇⁺ [m/s, rad/s, m/s] (9).
        residual: ‖ṽ_H − ṗ_CoM,k+1(ζ_k)‖, Algorithm 2's cost [m/s].
        impulse: Ground impulse Λ on the landing ankle [N·s].
        q: θ⁻ = θ⁺ at ζ_k [m, rad] (12).
        v_minus: θ̇⁻ [m/s, rad/s] (12).
        v_plus: θ̇⁺ [m/s, rad/s] (12).
        touchdown: How the touchdown velocity was chosen.
        status: Solver status.
        com_offset: δ: the hip reference is p_CoM − δ [m] (3).
        parameters: The NLP parameter vector p of the step (see ``PARAMETERS``), e.g. to
            solve the same step with another ``nlpsol`` plugin.
        plan_step: The plan's step this record's hip part comes from (its CoM flow).
        multipliers: The solver's multipliers (lam_x, lam_g) at the solution, or None where
            the path that solved it does not keep them (a generated chain): a re-plan's
            solver that takes a primal-dual start (IPOPT with ``warm_start_init_point``)
            starts the same step there (:func:`~phasewalk.trajectory.regenerate`).
    """

    index: int
    stance: Stance
    t_start: float
    t_end: float
    t_upright: float
    stance_ankle: np.ndarray
    landing: np.ndarray
    swing_control: np.ndarray
    trunk_control: np.ndarray
    touchdown_velocity: np.ndarray
    target_velocity: np.ndarray
    post_velocity: np.ndarray
    residual: float
    impulse: np.ndarray
    q: np.ndarray
    v_minus: np.ndarray
    v_plus: np.ndarray
    touchdown: Touchdown
    status: str
    com_offset: np.ndarray
    parameters: np.ndarray = field(repr=False)
    plan_step: StepPlan = field(repr=False)
    multipliers: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)

    @property
    def reference(self) -> np.ndarray:
        """θ_k: the step's reference parameters (:data:`STEP_REFERENCE`, for
        :func:`step_outputs`)."""
        st = self.plan_step
        x = st.start_state
        return np.concatenate([[self.t_start, self.t_end, self.t_upright],
                               [x[0], x[1], x[3], x[4], st.omega], st.pivot, st.surface,
                               self.com_offset,
                               np.asarray(self.swing_control, float).ravel(order="F"),
                               np.asarray(self.trunk_control, float).ravel(order="F")])

    @property
    def post_swing_velocity(self) -> np.ndarray:
        """ṽ_Sw,k: the next step's initial swing velocity [m/s]."""
        return self.post_velocity[6:9]

    @property
    def post_trunk_rate(self) -> np.ndarray:
        """ṽ_Tr,k: the next step's initial trunk rates [rad/s]."""
        return self.post_velocity[3:6]

    @property
    def post_hip_velocity(self) -> np.ndarray:
        """ṽ_H,k [m/s]."""
        return self.post_velocity[0:3]


@dataclass(frozen=True, slots=True)
class NominalTrajectory:
    """Nominal p(t) of Eq. 20 for a plan, and Algorithm 2's per-step records.

    Attributes:
        plan: The plan (the latest one after a re-plan).
        steps: Per-step records, in order of k.
        settings: The trajectory-generator settings used.
        com_offset: δ [m] (3): the hip references are p_CoM(t) − δ, the measured CoM state is
            (p_H + δ, ṗ_H).
        ground: Sagittal position and height (x, z) of the footholds whose patches make the
            ground (``physics.ground``) [m] (N×2): those of the plan first generated; a re-plan
            moves footholds, not the ground.

    A trajectory regenerated for its first steps only (:func:`regenerate` with ``steps``)
    has no records for the plan's later steps yet (:attr:`complete` is False) until
    :func:`complete` adds them.
    """

    plan: Plan
    steps: tuple[StepRecord, ...]
    settings: Trajectory
    com_offset: np.ndarray
    ground: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)), repr=False)
    _lazy: dict[str, ca.Function] = field(default_factory=dict, init=False, repr=False,
                                          compare=False)

    @property
    def outputs(self) -> ca.Function:
        """Function ``outputs``: input ``t`` [s]; outputs ``p`` (9), ``dp`` (9), ``ddp`` (9):
        p(t), ṗ(t), p̈(t) in the order of Eq. 20 for the step containing t (built on first
        use; the simulator evaluates :func:`step_outputs` per step instead)."""
        if "outputs" not in self._lazy:
            self._lazy["outputs"] = _outputs_function(self.steps)
        return self._lazy["outputs"]

    @property
    def complete(self) -> bool:
        """Whether every step of the plan has its record."""
        return self.steps[-1].index == self.plan.steps[-1].index

    def record(self, index: int) -> StepRecord:
        """The record of step k = ``index``.

        Raises:
            TrajectoryError: If there is none (e.g. not regenerated yet).
        """
        for rec in reversed(self.steps):
            if rec.index == index:
                return rec
        raise TrajectoryError("nominal", "no_record",
                              f"step {index} has no record (steps {self.steps[0].index}.."
                              f"{self.steps[-1].index})")

    def step_reference(self, index: int, t: float
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """p, ṗ, p̈ of step k = ``index`` at t, extended linearly outside its window
        [ζ_{k−1}, ζ_k) (p̈ = 0: what the simulator tracks around early or late landings)."""
        rec = self.record(index)
        lo, hi = rec.t_start, rec.t_end - WINDOW_EDGE
        th = rec.reference
        if lo <= t <= hi:
            return tuple(np.asarray(o).ravel() for o in step_outputs()(t, th))  # type: ignore[return-value]
        edge = hi if t > hi else lo
        p, dp, _ = (np.asarray(o).ravel() for o in step_outputs()(edge, th))
        return p + dp * (t - edge), dp, np.zeros(9)

    @property
    def landing_instants(self) -> tuple[float, ...]:
        """(ζ_1, ..., ζ_N) [s]."""
        return tuple(r.t_end for r in self.steps)

    def step_at(self, t: float) -> StepRecord:
        """The record whose interval [ζ_{k−1}, ζ_k) holds t (the first/last outside)."""
        i = int(np.searchsorted(self.landing_instants, t, side="right"))
        return self.steps[min(i, len(self.steps) - 1)]

    def stance_at(self, t: float) -> Stance:
        """Stance foot at time t (the new stance at exactly ζ_k)."""
        return self.step_at(t).stance

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Numeric p(t), ṗ(t), p̈(t) (9 each) of the record holding t (as ``outputs``)."""
        p, dp, ddp = step_outputs()(t, self.step_at(t).reference)
        return np.array(p).ravel(), np.array(dp).ravel(), np.array(ddp).ravel()

    def com_state(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The CoM state (x, y, z, ẋ, ẏ, ż) the plan is compared with: (p_H + δ, ṗ_H)
        from the floating-base coordinates q[0:3], v[0:3]."""
        # np.concatenate, not np.r_ (which costs ~10 µs of index parsing on every tick)
        return np.concatenate((np.asarray(q[0:3], float) + self.com_offset,
                               np.asarray(v[0:3], float)))

    @property
    def residuals(self) -> tuple[float, ...]:
        """Algorithm 2's residual per step [m/s]."""
        return tuple(r.residual for r in self.steps)



def _outputs_function(records: Sequence[StepRecord]) -> ca.Function:
    t = ca.SX.sym("t")
    out = list(step_outputs()(t, ca.DM(records[-1].reference)))
    for rec in reversed(records[:-1]):
        mine = step_outputs()(t, ca.DM(rec.reference))
        out = [ca.if_else(t < rec.t_end, mine[i], out[i]) for i in range(3)]
    return ca.Function("outputs", [t], out, ["t"], ["p", "dp", "ddp"])
