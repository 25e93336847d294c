r"""A re-plan whose current step is flowed directly, for states Algorithm 1 cannot start from.

Algorithm 1 (:func:`~phasewalk.planner.keyframes.plan_from_state`) describes step k's curve
through the disturbed state by its apex velocity, ẋ_apex² = ẋ² − ω² (x − p)², so it needs the
orbital energy E = ẋ² − ω² (x − p)² about the pivot p to be positive and ẋ > 0. After a
backward push neither need hold while the CoM still walks on: a CoM ahead of the pivot moving
forward slowly (E < 0) accelerates on, and one ahead of it pushed backward (ẋ < 0, E < 0)
turns before it and comes forward again. What decides is the divergent component
ξ = x + ẋ/ω: the CoM reaches any x_s > x moving forward iff ξ > p.

:func:`flowed_switch_replan` builds step k from the PIPM flow about its pivot (Eq. 4) to the
plan's switch position x_s (where the planned CoM surfaces of steps k and k+1 meet, so the
surfaces stay as planned): with d = x − p = A e^{ωτ} + B e^{−ωτ}, A = (ξ − p)/2,
B = (x − ẋ/ω − p)/2, the switch comes after τ = ln(z)/ω with z the larger root of
A z² − (x_s − p) z + B = 0, at ẋ_s = ω (A z − B/z). Step k+1 starts there; its curve through
(x_s, ẋ_s) needs ẋ_s² − ω'² (x_s − p')² > 0 about its own pivot p' = x_{k+1} + u', and when the
ankle alone does not give it, p' is moved toward the heel (at most ``heel``). Algorithm 1 plans
steps k+1 .. N from the switch state with step k+1's plane kept. Both pivots are the steps'
feet in the returned plan; the caller puts the ankles back (:func:`~phasewalk.planner.sole.
on_sole`) and re-places the lateral feet (:func:`~phasewalk.planner.recapture.
recapture_lateral`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from phasewalk.exceptions import PlanningError
from phasewalk.planner.keyframes import Keyframes, Plan, StepPlan, plan_from_state
from phasewalk.problem import Planner, Replanning, Stance

__all__ = ["PLACEHOLDER_SPEED", "flowed_switch_replan", "time_to_reach"]

PLACEHOLDER_SPEED = 1.0
"""Lateral CoM speed of the placeholder state given to Algorithm 1 at the switch [m/s] (its
lateral feet are replaced by the caller; it keeps them on their sides, as in
:func:`~phasewalk.planner.recapture.capture_replan`)."""


def time_to_reach(x: float, xd: float, pivot: float, omega: float, target: float
                  ) -> tuple[float, float]:
    r"""When and how fast the CoM, flowing by the PIPM about ``pivot`` (Eq. 4, sagittal),
    first reaches ``target`` > x moving forward (module docstring).

    Args:
        x: CoM position [m].
        xd: CoM velocity [m/s].
        pivot: The pivot's position [m].
        omega: ω [1/s].
        target: The position to reach [m] (> x).

    Returns:
        (τ [s], ẋ at target [m/s]).

    Raises:
        PlanningError: If the CoM does not reach it (ξ = x + ẋ/ω ≤ pivot, or target ≤ x).
    """
    if not target > x:
        raise PlanningError(f"CoM x = {x:.4g} m is past the switch x = {target:.4g} m")
    a = 0.5 * (x + xd / omega - pivot)
    b = 0.5 * (x - xd / omega - pivot)
    if not a > 0:
        raise PlanningError(f"the CoM (x = {x:.4g} m, ẋ = {xd:.4g} m/s) turns back before "
                            f"the pivot x = {pivot:.4g} m (ξ = {x + xd / omega:.4g} m)")
    d = target - pivot
    z = (d + np.sqrt(d * d - 4.0 * a * b)) / (2.0 * a)  # d² − 4ab ≥ 0: a > 0, the CoM passes d
    return float(np.log(z) / omega), float(omega * (a * z - b / z))


def flowed_switch_replan(plan: Plan, planner: Planner, replanning: Replanning, t: float,
                         start: Sequence[float], step: int, cop: float, heel: float,
                         min_time: float = 0.0) -> tuple[Plan, float]:
    """The re-plan of step k flowed about the pivot foot + ``cop`` to the plan's switch
    position, steps k+1 .. N by Algorithm 1 from there (module docstring).

    Args:
        plan: The plan in effect.
        planner: Planner settings.
        replanning: Bounds (the smallest apex velocity step k+1 may start with).
        t: Time of the disturbed state [s].
        start: The disturbed CoM state (x, y, z, ẋ, ẏ, ż) [m, m/s].
        step: Current step index k.
        cop: Step k's pivot offset from its ankle, sagittal [m].
        heel: The largest backward pivot offset of step k+1 [m] (≥ 0).
        min_time: The least time to the switch [s] (the swing foot's).

    Returns:
        (the plan with steps k and k+1's feet at their pivots, step k+1's pivot offset [m]).

    Raises:
        PlanningError: If step k is not in the plan with a step after it, the CoM does not
            reach the switch moving forward, or step k+1 cannot start from it.
    """
    j = next((i for i, s in enumerate(plan.steps) if s.index == step), None)
    if j is None or j + 1 >= len(plan.steps):
        raise PlanningError(f"flowed switch: step {step} is not a step of the plan with a "
                            "step after it")
    cur, nxt, kf = plan.steps[j], plan.steps[j + 1], plan.keyframes
    s = np.asarray(start, float)
    p, w = cur.foot[0] + cop, cur.omega
    x_s = cur.switch_state[0]
    tau, xd_s = time_to_reach(s[0], s[3], p, w, x_s)
    if not tau > max(min_time, 0.0):
        raise PlanningError(f"flowed switch: step {step}'s CoM reaches the switch in "
                            f"{1e3 * tau:.0f} ms, under {1e3 * min_time:.0f} ms")
    v_min2 = replanning.apex_velocity_min ** 2
    w1 = nxt.omega
    room = xd_s**2 - v_min2
    if not room > 0:
        raise PlanningError(f"flowed switch: the CoM reaches the switch x = {x_s:.4g} m at "
                            f"ẋ = {xd_s:.4g} m/s, below the smallest apex velocity")
    u1 = float(min(0.0, x_s + np.sqrt(room) / w1 - nxt.foot[0]))  # p' ≤ x_s + √room / ω'
    if u1 < -heel - 1e-12:
        raise PlanningError(f"flowed switch: step {step + 1}'s pivot would have to move "
                            f"{-1e3 * u1:.0f} mm toward the heel (at most {1e3 * heel:.0f} mm)")
    t_s = t + tau
    side = 1.0 if nxt.stance is Stance.LEFT else -1.0
    a1, b1, c1 = nxt.surface
    z_s = a1 * x_s + b1 * plan.y_line + c1
    placeholder = (x_s, plan.y_line, z_s, xd_s, -side * PLACEHOLDER_SPEED, a1 * xd_s)
    fx = list(kf.foot_x[j + 1:])
    fx[0] = nxt.foot[0] + u1
    surfaces = list(kf.surfaces[j + 1:])
    surfaces[0] = tuple(nxt.surface)  # step k+1's plane kept: it meets step k's at x_s
    sub = Keyframes(tuple(fx), kf.terrain_height[j + 1:], kf.apex_velocity[j + 1:],
                    kf.com_height[j + 1:], tuple(surfaces))
    rest = plan_from_state(planner, sub, placeholder, t_s, first_index=step + 1,
                           first_stance=nxt.stance, first_foot_y=nxt.foot[1])
    a, b, c = cur.surface
    e_k = s[3] ** 2 - w**2 * (s[0] - p) ** 2
    y, yd = s[1], s[4]
    # the apex velocity the automaton's bundle and a later re-plan see (E_k < 0 has no apex)
    v_k = float(max(np.sqrt(max(e_k, 0.0)), replanning.apex_velocity_min))
    first = StepPlan(step, cur.stance, (p, cur.foot[1], cur.foot[2]), tuple(cur.surface), w,
                     v_k, t, t_s,
                     (float(s[0]), float(y), a * s[0] + b * y + c, float(s[3]), float(yd),
                      a * s[3] + b * yd),
                     (x_s, plan.y_line, a * x_s + b * plan.y_line + c, xd_s,
                      -side * PLACEHOLDER_SPEED, a * xd_s))
    rk = rest.keyframes
    keyframes = Keyframes((p, *rk.foot_x), (kf.terrain_height[j], *rk.terrain_height),
                          (first.apex_velocity, *rk.apex_velocity),
                          (kf.com_height[j], *rk.com_height),
                          (tuple(cur.surface), *rk.surfaces))
    new = dataclasses.replace(rest, steps=(first, *rest.steps), keyframes=keyframes,
                              y_line=plan.y_line)
    return new, u1
