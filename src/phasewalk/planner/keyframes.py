r"""Nominal non-periodic planner: Algorithm 1 and the keyframe map Φ of Def. 4.

Inputs as in Algorithm 1: CoM surfaces (explicit, or constructed from desired CoM heights
above the footholds), sagittal foot positions x_foot,k, foot heights z_foot,k, apex velocities
ẋ_apex,k, zero torso torques; plus the lateral step width and the initial CoM state.

Conventions of the plan:

* The M keyframes give M phase-space curves. Steps k = 1..N with N = M − 1 are walked; the last
  keyframe is only the landing target: its foot lands at ζ_N and its curve (apex velocity and
  ω) only sets where step N's curve is cut. So a walk always ends with a landing.
* Sagittal switch k is where the curves of steps k and k+1 intersect, the root between the two
  feet; the landing instant ζ_k is when the flow of step k reaches it (ζ_0 = start time).
* Lateral synchronization: the lateral foot of step k ≥ 2 is solved so that the lateral CoM
  crosses the walking line y_line exactly at the sagittal landing instant ζ_k, which makes the
  lateral switch (the intersection of consecutive lateral curves) happen at ζ_k. The first
  foot lies on the nominal pattern y_line ± w/2 (+ for a left stance) and the initial lateral
  velocity is solved instead; in a re-plan the current stance foot stays where it is and the
  following feet are re-searched. The landing target lies on the nominal pattern.
* Constructed surfaces (b = 0) form a continuous piecewise-linear CoM path: its vertices lie
  at the switch positions, on the chord between consecutive apex points (x_foot,k,
  z_foot,k + com_height,k), and each step's plane joins its two vertices (the first and last
  plane pass through their apex point). ω_k then follows from the surface by Eq. 5; since the
  switch positions depend on ω, the construction is iterated to a fixed point. Explicit
  surfaces are checked to meet their neighbours at the switch positions.
* Across a switch the CoM position, ẋ and ẏ are continuous; ż = a ẋ + b ẏ jumps by the slope
  change, which the middle layer absorbs at the impact.

All of it is one symbolic Function,
:func:`phasewalk.planner.state_space_planner.algorithm1` (the fixed point unrolled);
:func:`plan` and :func:`plan_from_state` evaluate it and turn its outputs into a :class:`Plan`,
raising a :class:`PlanningError` that names the step where a check fails.
:func:`phasewalk.trajectory.reach.terrain_plan` first chooses keyframes the robot's legs can
walk (:mod:`phasewalk.planner.keyframe_optimization`); :func:`plan` takes them verbatim.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from phasewalk.buffered import BufferedFunction
from phasewalk.exceptions import PlanningError, ProblemError
from phasewalk.planner import pipm
from phasewalk.planner.state_space_planner import (
    FIXED_POINT_ITERATIONS,
    algorithm1,
    com_function,
    keyframe_map,
    lateral_placement,
)
from phasewalk.problem import Planner, Problem, Stance, Step

__all__ = ["Keyframes", "Plan", "StepPlan", "keyframe_map", "lateral_placement", "plan",
           "plan_from_state", "plan_keyframes"]

_FIXED_POINT_TOL = 1e-10  # [1/s] last change of ω the surface construction may leave


@dataclass(frozen=True, slots=True)
class Keyframes:
    """Algorithm 1's per-keyframe inputs; the last entry is the landing target.

    Attributes:
        foot_x: Sagittal foot positions x_foot,k [m], increasing.
        terrain_height: Foot heights z_foot,k [m].
        apex_velocity: Apex velocities ẋ_apex,k [m/s].
        com_height: Desired CoM heights above the footholds [m] (constructed surfaces).
        surfaces: Explicit surfaces (a, b, c) per keyframe, or None to construct it.
    """

    foot_x: tuple[float, ...]
    terrain_height: tuple[float, ...]
    apex_velocity: tuple[float, ...]
    com_height: tuple[float, ...]
    surfaces: tuple[tuple[float, float, float] | None, ...]

    def __post_init__(self) -> None:
        m = len(self.foot_x)
        if m < 2:
            raise ProblemError("keyframes.foot_x", list(self.foot_x), "needs at least 2 entries")
        for name in ("terrain_height", "apex_velocity", "com_height", "surfaces"):
            if len(getattr(self, name)) != m:
                raise ProblemError(f"keyframes.{name}", len(getattr(self, name)),
                                   f"must have {m} entries like foot_x")
        for k in range(m):
            if k and self.foot_x[k] <= self.foot_x[k - 1]:
                raise ProblemError(f"keyframes.foot_x[{k}]", self.foot_x[k], "must increase")
            if not self.apex_velocity[k] > 0:
                raise ProblemError(f"keyframes.apex_velocity[{k}]", self.apex_velocity[k],
                                   "must be > 0 [m/s]")

    @classmethod
    def from_steps(cls, steps: Sequence[Step]) -> Keyframes:
        """The keyframes of a problem's steps."""
        return cls(tuple(s.foot_x for s in steps), tuple(s.terrain_height for s in steps),
                   tuple(s.apex_velocity for s in steps), tuple(s.com_height for s in steps),
                   tuple(tuple(s.surface) if s.surface is not None else None for s in steps))


@dataclass(frozen=True, slots=True)
class StepPlan:
    """One planned step k, from ζ_{k−1} to its landing instant ζ_k.

    Attributes:
        index: k (1-based; a re-plan keeps the numbering of the original plan).
        stance: Stance foot of the step.
        foot: Stance-foot position p_foot,k (x, y, z) [m].
        surface: CoM surface (a_k, b_k, c_k) of Eq. 3.
        omega: ω_k of Eq. 5 [1/s].
        apex_velocity: ẋ_apex,k of the step's sagittal curve [m/s].
        t_start: ζ_{k−1} (or the re-planning time) [s].
        t_end: Landing instant ζ_k, when the next foot lands [s].
        start_state: CoM (x, y, z, ẋ, ẏ, ż) at t_start, on this step's surface [m, m/s].
        switch_state: CoM state at t_end, still on this step's surface (pre-impact).
        cop: The planned centre of pressure on the stance sole, relative to the ankle
            (sagittal, lateral) [m]: the PIPM's pivot is ``pivot`` = foot + cop (a constant
            ankle torque, a moved pivot of Eq. 4). Zero (the point foot) except in a re-plan
            that uses the sole against a push (:mod:`phasewalk.planner.sole`).
    """

    index: int
    stance: Stance
    foot: tuple[float, float, float]
    surface: tuple[float, float, float]
    omega: float
    apex_velocity: float
    t_start: float
    t_end: float
    start_state: tuple[float, ...]
    switch_state: tuple[float, ...]
    cop: tuple[float, float] = (0.0, 0.0)

    @property
    def duration(self) -> float:
        """ζ_k − ζ_{k−1} [s]."""
        return self.t_end - self.t_start

    @property
    def pivot(self) -> tuple[float, float, float]:
        """The PIPM's pivot, the stance foot moved by the planned centre of pressure [m]."""
        if self.cop == (0.0, 0.0):
            return self.foot
        return (self.foot[0] + self.cop[0], self.foot[1] + self.cop[1], self.foot[2])


@dataclass(frozen=True, slots=True)
class Plan:
    """The nominal CoM plan of Algorithm 1, consumed by the bundles, re-planning, Algorithm 2
    and the simulator.

    Attributes:
        steps: The walked steps k, in order.
        next_foot: The foot that lands at ζ_N (x, y, z) [m] (the landing target keyframe).
        next_stance: Its stance for the step after the plan.
        next_surface: The landing target's CoM surface (a, b, c) (sets the post-impact ż).
        next_omega: The landing target's ω [1/s].
        next_apex_velocity: The landing target's apex velocity [m/s].
        keyframes: The keyframes the plan was built from (for re-planning).
        y_line: Lateral walking line [m].
        gravity: g [m/s²].
        mass: m [kg].

    ``com`` (a Function) is built on first use: a re-plan's Plan is numbers only.
    """

    steps: tuple[StepPlan, ...]
    next_foot: tuple[float, float, float]
    next_stance: Stance
    next_surface: tuple[float, float, float]
    next_omega: float
    next_apex_velocity: float
    keyframes: Keyframes
    y_line: float
    gravity: float
    mass: float
    _lazy: dict[str, ca.Function] = field(default_factory=dict, init=False, compare=False,
                                          repr=False)

    @property
    def com(self) -> ca.Function:
        """Function ``com``: input ``t`` [s]; outputs ``p`` [m], ``v`` [m/s], ``a`` [m/s²]:
        p_CoM(t), ṗ_CoM(t), p̈_CoM(t). At t = ζ_k it gives step k+1's (post-switch) values;
        outside [t_start, t_end] it extends the first and last steps' flows."""
        if "com" not in self._lazy:
            self._lazy["com"] = _com_function(self)
        return self._lazy["com"]

    @property
    def t_start(self) -> float:
        """Start time of the plan [s]."""
        return self.steps[0].t_start

    @property
    def t_end(self) -> float:
        """The last landing instant ζ_N [s]."""
        return self.steps[-1].t_end

    @property
    def duration(self) -> float:
        """ζ_N − t_start [s]."""
        return self.t_end - self.t_start

    @property
    def landing_instants(self) -> tuple[float, ...]:
        """(ζ_1, ..., ζ_N) [s]."""
        return tuple(s.t_end for s in self.steps)

    def step_at(self, t: float) -> StepPlan:
        """The step whose interval [ζ_{k−1}, ζ_k) holds t (the first/last outside the plan)."""
        i = int(np.searchsorted(self.landing_instants, t, side="right"))
        return self.steps[min(i, len(self.steps) - 1)]

    def com_at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Numeric p_CoM(t), ṗ_CoM(t), p̈_CoM(t) [m, m/s, m/s²] (as ``com``, in numpy: the
        torque-free flow of Eq. 4 of the step holding t)."""
        s = self.step_at(t)
        x, w, tau = s.start_state, s.omega, float(t) - s.t_start
        ch, sh = np.cosh(w * tau), np.sinh(w * tau)
        f = s.pivot
        d = [(x[j] - f[j]) * ch + x[3 + j] / w * sh for j in (0, 1)]
        v = [(x[j] - f[j]) * w * sh + x[3 + j] * ch for j in (0, 1)]
        a, b, c = s.surface
        px, py = f[0] + d[0], f[1] + d[1]
        return (np.array([px, py, a * px + b * py + c]),
                np.array([v[0], v[1], a * v[0] + b * v[1]]),
                w**2 * np.array([d[0], d[1], a * d[0] + b * d[1]]))


def plan(problem: Problem) -> Plan:
    r"""Algorithm 1 for a problem: the nominal plan from t = 0.

    The initial CoM state is (initial_x, initial_y) on step 1's surface with ẋ on step 1's
    phase curve and ẏ solved so that the CoM crosses the walking line y_line = initial_y at ζ_1.

    Raises:
        PlanningError: If a surface is not above its foot, two consecutive curves do not cross
            between the feet, surfaces do not meet, or a lateral foot falls on the wrong side.
    """
    return plan_keyframes(problem.planner, Keyframes.from_steps(problem.steps))


def plan_keyframes(planner: Planner, keyframes: Keyframes) -> Plan:
    r"""Algorithm 1 for given keyframes from t = 0 (as :func:`plan`, which uses the problem's
    steps verbatim).

    Raises:
        PlanningError: As :func:`plan`.
    """
    p = planner
    return _solve(p, keyframes, x0=p.initial_x, y0=p.initial_y, xd0=None, yd0=None, t0=0.0,
                  first_index=1, first_stance=p.first_stance, first_foot_y=None)


def plan_from_state(planner: Planner, keyframes: Keyframes, state: Sequence[float], t: float,
                    *, first_index: int, first_stance: Stance, first_foot_y: float,
                    call: BufferedFunction | None = None, y_line: float | None = None) -> Plan:
    r"""Algorithm 1 from an arbitrary CoM state at time t within a step (re-planning).

    The first keyframe is the current step (its foot is down at (foot_x[0], first_foot_y,
    terrain_height[0])); its apex velocity is replaced by the one of the curve through the
    state, ẋ_apex² = ẋ² − ω² (x − x_foot)². The state's z and ż are not used (the CoM follows
    the surfaces).

    Args:
        planner: Planner settings (gravity, mass, step width, walking line initial_y).
        keyframes: The current and following keyframes; the last is the landing target.
        state: CoM (x, y, z, ẋ, ẏ, ż) at t [m, m/s].
        t: Current time [s].
        first_index: Index k of the current step.
        first_stance: Stance of the current step.
        first_foot_y: Lateral position of the current stance foot [m].
        call: :func:`algorithm1` for these keyframes through a caller's buffer (a re-planning
            solver's), or None.
        y_line: The plan's ``y_line`` [m] (a re-plan keeps the plan's in effect); None for
            ``planner.initial_y``, the walking line the lateral feet are checked against in
            either case.

    Raises:
        PlanningError: As :func:`plan`, or if the state does not move forward over the
            current foot or is already past the switch.
    """
    s = [float(v) for v in state]
    if len(s) != 6:
        raise PlanningError(f"state must have 6 entries (x, y, z, ẋ, ẏ, ż), got {len(s)}")
    if not s[3] > 0:
        raise PlanningError(f"step {first_index}: sagittal CoM velocity {s[3]:.4g} m/s must be > 0")
    return _solve(planner, keyframes, x0=s[0], y0=s[1], xd0=s[3], yd0=s[4], t0=float(t),
                  first_index=first_index, first_stance=first_stance, first_foot_y=first_foot_y,
                  call=call, y_line=y_line)


def _side(stance: Stance) -> float:
    return 1.0 if stance is Stance.LEFT else -1.0


def _solve(pl: Planner, kf: Keyframes, *, x0: float, y0: float, xd0: float | None,
           yd0: float | None, t0: float, first_index: int, first_stance: Stance,
           first_foot_y: float | None, call: BufferedFunction | None = None,
           y_line: float | None = None) -> Plan:
    """Evaluate :func:`algorithm1` and check its outputs (errors name the step); the Plan's
    ``y_line`` is ``y_line`` (None: the walking line ``planner.initial_y``)."""
    m, g = len(kf.foot_x), pl.gravity
    n = m - 1
    stances = [first_stance]
    for _ in range(n):
        stances.append(stances[-1].other)
    line, half = pl.initial_y, 0.5 * pl.step_width
    if x0 >= kf.foot_x[1]:
        raise PlanningError(f"step {first_index}: CoM x = {x0:.4g} m is not behind the next "
                            f"foot x = {kf.foot_x[1]:.4g} m")
    inputs = dict(
        foot_x=kf.foot_x, terrain_height=kf.terrain_height,
        apex_velocity=kf.apex_velocity, com_height=kf.com_height,
        surfaces=np.array([list(s) if s is not None else [0.0] * 3 for s in kf.surfaces]).T,
        explicit=[float(s is not None) for s in kf.surfaces],
        first_side=_side(first_stance), y_line=line, step_width=pl.step_width,
        first_foot_y=line + _side(first_stance) * half if first_foot_y is None
        else first_foot_y, x0=x0, y0=y0, xd0=0.0 if xd0 is None else xd0,
        yd0=0.0 if yd0 is None else yd0, from_state=float(xd0 is not None), t0=t0, gravity=g,
        t=t0)
    if call is not None and call.function.name() == f"algorithm1_{m}":
        o = call.shaped(**inputs)
    else:
        out = algorithm1(m)(**{k: ca.DM(v) for k, v in inputs.items()})
        o = {k: np.array(val) for k, val in out.items()}
    # tolist: the same Python floats as float() of each entry, without a loop over them
    feet = [tuple(c) for c in o["feet"].T.tolist()]
    surf = [tuple(c) for c in o["surfaces_out"].T.tolist()]
    z_initial = o["z_apex_initial"].ravel()
    for k in range(m):  # the surfaces the construction starts from must be above the feet
        if not z_initial[k] > 0:
            pipm.omega_from_surface(surf[k] if kf.surfaces[k] is not None else
                                    (0.0, 0.0, kf.terrain_height[k] + kf.com_height[k]),
                                    feet[k], g, first_index + k)
    if xd0 is not None:
        v2 = xd0**2 - (g / z_initial[0]) * (x0 - kf.foot_x[0]) ** 2
        if not v2 > 0:
            raise PlanningError(f"step {first_index}: CoM state (x = {x0:.4g} m, ẋ = "
                                f"{xd0:.4g} m/s) does not pass over the stance foot "
                                f"(orbital energy {0.5 * v2:.4g} m²/s² ≤ 0)")
    for flags in (o["exists_initial"].ravel(), o["exists"].ravel()):
        for k in range(n):
            if not flags[k]:
                raise PlanningError(f"step {first_index + k}: its phase-space curve does not "
                                    f"cross the curve of step {first_index + k + 1} between "
                                    f"x = {kf.foot_x[k]:.4g} and {kf.foot_x[k + 1]:.4g} m")
    z_apex = o["z_apex"].ravel()
    for k in range(m):
        if not z_apex[k] > 0:
            pipm.omega_from_surface(surf[k], feet[k], g, first_index + k)
    xs = o["x_switch"].ravel()
    if x0 >= xs[0]:
        raise PlanningError(f"step {first_index}: CoM x = {x0:.4g} m is past the switch "
                            f"x = {xs[0]:.4g} m")
    change = float(o["fixed_point_change"].item())
    if not change < _FIXED_POINT_TOL:
        raise PlanningError(f"CoM surface construction did not converge in "
                            f"{FIXED_POINT_ITERATIONS} iterations (last change of ω "
                            f"{change:.3g} 1/s)")
    gaps = o["surface_gap"].ravel()
    for k in range(n):
        if abs(gaps[k]) > 1e-6:
            raise PlanningError(f"steps {first_index + k} and {first_index + k + 1}: CoM "
                                f"surfaces do not meet at the switch x = {xs[k]:.4f} m (gap "
                                f"{gaps[k]:.3g} m)")
    for k in range(1, m):
        if _side(stances[k]) * (feet[k][1] - line) <= 0:
            raise PlanningError(f"step {first_index + k}: lateral foot y = {feet[k][1]:.4g} m "
                                f"is on the wrong side of the walking line y = {line:.4g} m "
                                f"for a {stances[k].value} stance")
    w, v = o["omega"].ravel().tolist(), o["apex_velocity_out"].ravel().tolist()
    t_end = o["t_end"].ravel().tolist()
    starts, switches = o["start_state"].T.tolist(), o["switch_state"].T.tolist()
    records, t_k = [], t0
    for k in range(n):
        records.append(StepPlan(first_index + k, stances[k], feet[k], surf[k], w[k], v[k], t_k,
                                t_end[k], tuple(starts[k]), tuple(switches[k])))
        t_k = t_end[k]
    return Plan(tuple(records), feet[-1], stances[-1], surf[-1], w[-1], v[-1],
                dataclasses.replace(kf, apex_velocity=tuple(v)),
                line if y_line is None else y_line, g, pl.mass)


def _com_function(plan: Plan) -> ca.Function:
    """The ``com`` Function of a plan: each step's PIPM flow (Eq. 4) in its window
    (:func:`~phasewalk.planner.state_space_planner.com_function`)."""
    steps = plan.steps
    return com_function([list(s.start_state) for s in steps], [s.t_end for s in steps],
                        steps[0].t_start, [s.omega for s in steps],
                        [s.pivot for s in steps], [s.surface for s in steps])
