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
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from phasewalk.exceptions import PlanningError, ProblemError
from phasewalk.planner import pipm
from phasewalk.problem import Planner, Problem, Stance, Step

__all__ = ["Keyframes", "Plan", "StepPlan", "keyframe_map", "lateral_placement", "plan",
           "plan_from_state"]

_TOL = 1e-13
_MAX_ITER = 100


@functools.cache
def keyframe_map() -> ca.Function:
    r"""The keyframe map Φ of Def. 4 (Eq. 9) with zero torso torques.

    (ẋ_apex,q+1, x_foot,q+1) = Φ(ẋ_apex,q, x_foot,q, u), u = (ω_q, ω_q+1, x_foot,q+1,
    ẋ_apex,q+1). The switch is the intersection of ẋ² = ẋ_apex,q² + ω_q² (x − x_foot,q)² with
    the next curve, the root of an increasing quadratic between the feet (numerically stable
    form). ``next_apex_velocity`` is the apex velocity reached on the next curve from the
    switch state, equal to the keyframe when the switch exists.

    Returns:
        Function ``keyframe_map``: inputs ``apex_velocity`` [m/s], ``x_foot`` [m], ``omega``,
        ``omega_next`` [1/s], ``x_foot_next`` [m], ``apex_velocity_next`` [m/s]; outputs
        ``next_apex_velocity`` [m/s], ``next_x_foot`` [m], ``x_switch`` [m], ``xd_switch``
        [m/s], ``t_switch`` (apex q → switch) [s], ``duration`` (apex q → apex q+1) [s],
        ``exists`` (1 when the curves cross between the feet, else 0).
    """
    v, xf, w, wn, xfn, vn = (ca.SX.sym(n) for n in ("apex_velocity", "x_foot", "omega",
                                                    "omega_next", "x_foot_next",
                                                    "apex_velocity_next"))
    length = xfn - xf
    qa, qb, qc = w**2 - wn**2, 2 * wn**2 * length, v**2 - vn**2 - wn**2 * length**2
    d = -2 * qc / (qb + ca.sqrt(qb**2 - 4 * qa * qc))
    xs = xf + d
    xds = ca.sqrt(v**2 + w**2 * d**2)
    vreach = ca.sqrt(xds**2 - wn**2 * (xs - xfn) ** 2)
    ts = ca.asinh(w * d / v) / w
    dur = ts + ca.asinh(wn * (xfn - xs) / vn) / wn
    exists = ca.logic_and(qc < 0, v**2 + w**2 * length**2 - vn**2 > 0)
    return ca.Function("keyframe_map", [v, xf, w, wn, xfn, vn],
                       [vreach, xfn, xs, xds, ts, dur, exists],
                       ["apex_velocity", "x_foot", "omega", "omega_next", "x_foot_next",
                        "apex_velocity_next"],
                       ["next_apex_velocity", "next_x_foot", "x_switch", "xd_switch",
                        "t_switch", "duration", "exists"])


@functools.cache
def lateral_placement() -> ca.Function:
    r"""Lateral foot placement that brings the lateral CoM to y_line after a step of duration T.

    From y(T) = y_f + (y_0 − y_f) cosh ωT + ẏ_0/ω sinh ωT = y_line (flow of Eq. 4):
    y_f = (y_0 cosh ωT + ẏ_0/ω sinh ωT − y_line)/(cosh ωT − 1); ``yd1`` is ẏ(T). Starting on
    the line it gives y_f − y_line = (ẏ_0/ω) coth(ωT/2) and ẏ(T) = −ẏ_0.

    Returns:
        Function ``lateral_placement``: inputs ``y0`` [m], ``yd0`` [m/s], ``duration`` [s],
        ``omega`` [1/s], ``y_line`` [m]; outputs ``y_foot`` [m], ``yd1`` [m/s].
    """
    y0, yd0, T, w, yl = (ca.SX.sym(n) for n in ("y0", "yd0", "duration", "omega", "y_line"))
    ch, sh = ca.cosh(w * T), ca.sinh(w * T)
    yf = (y0 * ch + yd0 / w * sh - yl) / (ch - 1)
    yd1 = w * (y0 - yf) * sh + yd0 * ch
    return ca.Function("lateral_placement", [y0, yd0, T, w, yl], [yf, yd1],
                       ["y0", "yd0", "duration", "omega", "y_line"], ["y_foot", "yd1"])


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

    @property
    def duration(self) -> float:
        """ζ_k − ζ_{k−1} [s]."""
        return self.t_end - self.t_start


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
        d = [(x[j] - s.foot[j]) * ch + x[3 + j] / w * sh for j in (0, 1)]
        v = [(x[j] - s.foot[j]) * w * sh + x[3 + j] * ch for j in (0, 1)]
        a, b, c = s.surface
        px, py = s.foot[0] + d[0], s.foot[1] + d[1]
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
    p = problem.planner
    return _solve(p, Keyframes.from_steps(problem.steps), x0=p.initial_x, y0=p.initial_y,
                  xd0=None, yd0=None, t0=0.0, first_index=1, first_stance=p.first_stance,
                  first_foot_y=None)


def plan_from_state(planner: Planner, keyframes: Keyframes, state: Sequence[float], t: float,
                    *, first_index: int, first_stance: Stance, first_foot_y: float) -> Plan:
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
                  first_index=first_index, first_stance=first_stance, first_foot_y=first_foot_y)


def _side(stance: Stance) -> float:
    return 1.0 if stance is Stance.LEFT else -1.0


def _surfaces(kf: Keyframes, xs: np.ndarray, ys: np.ndarray, index0: int,
              check: bool = False) -> np.ndarray:
    """Given surfaces, or the piecewise-linear path through vertices at the switches.

    With ``check``, explicit neighbours must meet at the switches (only meaningful once the
    switch positions have converged).
    """
    m = len(kf.foot_x)
    apex = [(kf.foot_x[k], kf.terrain_height[k] + kf.com_height[k]) for k in range(m)]
    given = [np.array(s, float) if s is not None else None for s in kf.surfaces]
    zs = np.empty(m - 1)
    for k in range(m - 1):
        left, right = given[k], given[k + 1]
        if left is not None and right is not None:
            gap = (left - right) @ [xs[k], ys[k], 1.0]
            if check and abs(gap) > 1e-6:
                raise PlanningError(f"steps {index0 + k} and {index0 + k + 1}: CoM surfaces do "
                                    f"not meet at the switch x = {xs[k]:.4f} m (gap {gap:.3g} m)")
        if left is not None or right is not None:
            zs[k] = (left if left is not None else right) @ [xs[k], ys[k], 1.0]
        else:
            (xa, za), (xb, zb) = apex[k], apex[k + 1]
            zs[k] = za + (zb - za) * (xs[k] - xa) / (xb - xa)
    out = np.empty((m, 3))
    for k in range(m):
        if given[k] is not None:
            out[k] = given[k]
            continue
        pa = (xs[k - 1], zs[k - 1]) if k > 0 else apex[k]
        pb = (xs[k], zs[k]) if k < m - 1 else apex[k]
        slope = (pb[1] - pa[1]) / (pb[0] - pa[0])
        out[k] = (slope, 0.0, pa[1] - slope * pa[0])
    return out


def _solve(pl: Planner, kf: Keyframes, *, x0: float, y0: float, xd0: float | None,
           yd0: float | None, t0: float, first_index: int, first_stance: Stance,
           first_foot_y: float | None) -> Plan:
    m, g = len(kf.foot_x), pl.gravity
    n = m - 1
    xf, zf = np.array(kf.foot_x), np.array(kf.terrain_height)
    v = np.array(kf.apex_velocity, float)
    stances = [first_stance]
    for _ in range(n):
        stances.append(stances[-1].other)
    line, half = pl.initial_y, 0.5 * pl.step_width
    yf = np.array([line + _side(st) * half for st in stances])
    if first_foot_y is not None:
        yf[0] = first_foot_y
    if x0 >= xf[1]:
        raise PlanningError(f"step {first_index}: CoM x = {x0:.4g} m is not behind the next "
                            f"foot x = {xf[1]:.4g} m")
    phi = _keyframe_map_n(n)
    travel, lateral = pipm.travel_time(), lateral_placement()
    xs, ys = np.array(xf[:-1] + xf[1:]) / 2, np.full(n, line)
    surf = _surfaces(kf, xs, ys, first_index)
    w = np.array([pipm.omega_from_surface(surf[k], (xf[k], yf[k], zf[k]), g, first_index + k)
                  for k in range(m)])
    for _ in range(_MAX_ITER):
        if xd0 is None:
            xdot0 = float(np.sqrt(v[0] ** 2 + w[0] ** 2 * (x0 - xf[0]) ** 2))
        else:
            xdot0, v2 = xd0, xd0**2 - w[0] ** 2 * (x0 - xf[0]) ** 2
            if not v2 > 0:
                raise PlanningError(f"step {first_index}: CoM state (x = {x0:.4g} m, ẋ = "
                                    f"{xd0:.4g} m/s) does not pass over the stance foot "
                                    f"(orbital energy {0.5 * v2:.4g} m²/s² ≤ 0)")
            v[0] = np.sqrt(v2)
        out = phi(v[:-1], xf[:-1], w[:-1], w[1:], xf[1:], v[1:])
        xs, xds, ts, dur, ok = (np.asarray(out[i]).ravel() for i in (2, 3, 4, 5, 6))
        for k in range(n):
            if not ok[k]:
                raise PlanningError(f"step {first_index + k}: its phase-space curve does not "
                                    f"cross the curve of step {first_index + k + 1} between "
                                    f"x = {xf[k]:.4g} and {xf[k + 1]:.4g} m")
        if x0 >= xs[0]:
            raise PlanningError(f"step {first_index}: CoM x = {x0:.4g} m is past the switch "
                                f"x = {xs[0]:.4g} m")
        T = np.empty(n)
        T[0] = float(travel(x0, xdot0, xs[0], w[0], xf[0]))
        T[1:] = dur[:-1] - ts[:-1] + ts[1:]
        ydot0 = yd0
        if ydot0 is None:
            ch, sh = np.cosh(w[0] * T[0]), np.sinh(w[0] * T[0])
            ydot0 = float(w[0] * (line - yf[0] - (y0 - yf[0]) * ch) / sh)
        yk, ydk = y0, ydot0
        for k in range(n):
            if k > 0:
                yf[k] = float(lateral(yk, ydk, T[k], w[k], line)[0])
            ch, sh = np.cosh(w[k] * T[k]), np.sinh(w[k] * T[k])
            yk, ydk = (yf[k] + (yk - yf[k]) * ch + ydk / w[k] * sh,
                       w[k] * (yk - yf[k]) * sh + ydk * ch)
            if k > 0 or yd0 is None:
                # The placement puts y(ζ_k) on the walking line exactly; re-anchoring stops
                # round-off from growing by e^{ωT} per step along the unstable flow.
                yk = line
            ys[k] = yk
        surf = _surfaces(kf, xs, ys, first_index)
        w_new = np.array([pipm.omega_from_surface(surf[k], (xf[k], yf[k], zf[k]), g,
                                                  first_index + k) for k in range(m)])
        done = np.max(np.abs(w_new - w)) < _TOL
        w = w_new
        if done:
            break
    else:
        raise PlanningError(f"CoM surface construction did not converge in {_MAX_ITER} "
                            "iterations")
    _surfaces(kf, xs, ys, first_index, check=True)
    for k in range(1, m):
        if _side(stances[k]) * (yf[k] - line) <= 0:
            raise PlanningError(f"step {first_index + k}: lateral foot y = {yf[k]:.4g} m is on "
                                f"the wrong side of the walking line y = {line:.4g} m for a "
                                f"{stances[k].value} stance")
    feet = [(float(xf[k]), float(yf[k]), float(zf[k])) for k in range(m)]
    a0, b0, c0 = surf[0]
    state = np.array([x0, y0, a0 * x0 + b0 * y0 + c0, xdot0, ydot0, a0 * xdot0 + b0 * ydot0])
    records, t_k = [], t0
    for k in range(n):
        # the lateral velocity at the switch: the flow's (Eq. 4, torque-free)
        ch, sh = np.cosh(w[k] * T[k]), np.sinh(w[k] * T[k])
        v_end = (0.0, (state[1] - feet[k][1]) * w[k] * sh + state[4] * ch)
        # The switch state is Φ's exact (x_s, ẋ_s) with the synchronized lateral position, not
        # the propagated flow (equal to round-off), so that round-off does not grow by e^{ωT}
        # from step to step along the unstable flow.
        xk, yk, xdk, ydk = float(xs[k]), float(ys[k]), float(xds[k]), float(v_end[1])
        ak, bk, ck = surf[k]
        switch = (xk, yk, ak * xk + bk * yk + ck, xdk, ydk, ak * xdk + bk * ydk)
        records.append(StepPlan(first_index + k, stances[k], feet[k],
                                tuple(float(c) for c in surf[k]), float(w[k]), float(v[k]),
                                t_k, t_k + float(T[k]), tuple(float(c) for c in state),
                                tuple(float(c) for c in switch)))
        t_k += float(T[k])
        a, b, c = surf[k + 1]
        state = np.array([xk, yk, a * xk + b * yk + c, xdk, ydk, a * xdk + b * ydk])
    return Plan(tuple(records), feet[-1], stances[-1], tuple(float(c) for c in surf[-1]),
                float(w[-1]), float(v[-1]), dataclasses.replace(kf, apex_velocity=tuple(
                    float(c) for c in v)), line, g, pl.mass)


@functools.cache
def _keyframe_map_n(n: int) -> ca.Function:
    """Φ mapped over n consecutive keyframe pairs (built once per n)."""
    return keyframe_map().map(n)


def _com_function(plan: Plan) -> ca.Function:
    """The ``com`` Function of a plan: each step's PIPM flow (Eq. 4) in its window."""
    flow = pipm.pipm_flow(plan.mass, plan.gravity)
    t_sym = ca.SX.sym("t")
    exprs = [flow(ca.DM(s.start_state), t_sym - s.t_start, s.omega, ca.DM(s.foot),
                  ca.DM(s.surface), ca.DM.zeros(3)) for s in plan.steps]
    com = list(exprs[-1])
    for k in range(len(plan.steps) - 2, -1, -1):
        cond = t_sym < plan.steps[k].t_end
        com = [ca.if_else(cond, exprs[k][i], com[i]) for i in range(3)]
    return ca.Function("com", [t_sym], com, ["t"], ["p", "v", "a"])
