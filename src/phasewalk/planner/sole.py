r"""Re-planning on the sole: step k's PIPM pivot moved on the stance sole against a push.

The robot's stance foot is a sole with ankle torque, not a point: a constant centre of pressure
u on the sole is Eq. 4 about the pivot foot + u (``StepPlan.cop``, ``StepPlan.pivot``; the
plan's CoM flow, the references and the automaton use the pivot, the legs the ankle).
:func:`sole_pivot` chooses u against the disturbance and returns the plan in effect with step
k's foot at the pivot, for the re-planning NLP, Algorithm 1 and the lateral capture
(:mod:`phasewalk.planner.recapture`) to plan about; :func:`on_sole` puts the ankle back under a
candidate built from it (:mod:`phasewalk.sim.candidates`).

:func:`sagittal_pivot` is the sagittal half on its own (the ankle strategy against a push along
the walking direction): the pivot moved toward the toe against a forward push (the CoM brakes
on it, ẍ = ω² (x − p)) or toward the heel against a backward one (it pulls the CoM on over the
stance foot), with separate toe and heel reach, and only when the CoM still passes over the
moved pivot (its divergent component ξ = x + ẋ/ω ahead of the pivot: otherwise the CoM turns
back before it, and no forward plan exists). A heel pivot lengthens step k, and the lateral
pendulum, timed for the planned landing, would end it far sideways:
:func:`lateral_retimed_pivot` is the lateral centre of pressure that turns it back in time
(:func:`with_pivot_y` applies it). :func:`next_apex_scaled` scales step k+1's apex velocity
so that Algorithm 1 re-times the switch (:mod:`phasewalk.sim.sagittal_candidates`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from phasewalk.exceptions import PlanningError
from phasewalk.planner.keyframes import Plan

__all__ = ["MIN_SAGITTAL_SHIFT", "divergent_error", "lateral_retimed_pivot", "next_apex_scaled",
           "on_sole", "sagittal_pivot", "sole_pivot", "with_pivot_y"]

MIN_SAGITTAL_SHIFT = 0.01
"""Smallest sagittal pivot shift :func:`sagittal_pivot` plans with [m]: a smaller one re-plans
about (nearly) the ankle, which the point-foot candidates already do."""


def sole_pivot(plan: Plan, step: int, t: float, start: Sequence[float],
               reach: Sequence[float]) -> tuple[Plan, tuple[float, float]] | None:
    r"""The plan in effect with step k's PIPM pivot moved on the stance sole against a push
    (an ankle strategy: a constant centre of pressure u is Eq. 4 about foot + u), for the
    re-planning of step k to start from.

    The divergent component ξ = p + ṗ/ω of the disturbed state is ahead of the plan's by
    e (sagittal, lateral). Over the time τ left to the landing a pivot u moves it to
    (e − u) e^{ωτ} + u from the plan's, which is zero for u = e e^{ωτ}/(e^{ωτ} − 1); u is that,
    clipped to ``reach`` on each axis. In the returned plan step k's foot (and its keyframe's
    x) is the pivot, so the re-planning NLP, Algorithm 1 and the lateral capture plan about
    it; :func:`on_sole` puts the ankle back under a candidate built from it.

    Args:
        plan: The plan in effect.
        step: Current step index k.
        t: Time of the disturbed state [s].
        start: The disturbed CoM state (x, y, z, ẋ, ẏ, ż) [m, m/s].
        reach: The largest centre-of-pressure offset from the ankle (sagittal, lateral) [m]
            (inside the controller's enforced sole, with room for its tracking).

    Returns:
        (the plan with the moved pivot, u [m]), or None when step k is not in the plan, its
        landing has passed, or u is under 1 mm on both axes.
    """
    found = _cancelling_shift(plan, step, t, start)
    if found is None:
        return None
    j, shift = found
    lim = np.asarray(reach, float)
    u = np.clip(shift, -lim, lim)
    if np.all(np.abs(u) < 1e-3):
        return None
    moved = _moved(plan, j, (float(u[0]), float(u[1])))
    return None if moved is None else (moved, (float(u[0]), float(u[1])))


def _cancelling_shift(plan: Plan, step: int, t: float, start: Sequence[float]
                      ) -> tuple[int, np.ndarray] | None:
    """(position j of step k in the plan, the pivot shift (x, y) [m]) that cancels the
    divergent component's error e = Δp + Δṗ/ω at step k's landing under Eq. 4 about a moved
    pivot, u = e · g/(g − 1) with g = exp(ω (t_end − t)), unclipped; None when step k is not
    in the plan or its landing has passed."""
    j = next((i for i, st in enumerate(plan.steps) if st.index == step), None)
    if j is None or not t < plan.steps[j].t_end:
        return None
    cur = plan.steps[j]
    s = np.asarray(start, float)
    p_nom, v_nom, _ = plan.com_at(t)
    w = cur.omega
    e = (s[0:2] - p_nom[0:2]) + (s[3:5] - v_nom[0:2]) / w
    grow = np.exp(w * (cur.t_end - t))
    return j, e * grow / (grow - 1.0)


def _position(plan: Plan, step: int, what: str) -> int:
    """Where step k is in ``plan.steps``.

    Raises:
        PlanningError: If step k is not in the plan (naming ``what`` asked).
    """
    j = next((i for i, st in enumerate(plan.steps) if st.index == step), None)
    if j is None:
        raise PlanningError(f"{what}: step {step} is not in the plan")
    return j


def _moved(plan: Plan, j: int, u: tuple[float, float]) -> Plan | None:
    """The plan with the foot of its j-th step (and the keyframe's x) at foot + u, its plane
    kept; None when foot k+1 would not stay ahead of it."""
    cur = plan.steps[j]
    ankle = np.asarray(cur.foot, float)
    pivot = (float(ankle[0] + u[0]), float(ankle[1] + u[1]), float(ankle[2]))
    kf = plan.keyframes
    fx, surf = list(kf.foot_x), list(kf.surfaces)
    fx[j] = pivot[0]
    if j + 1 < len(fx) and not fx[j] < fx[j + 1]:
        return None
    surf[j] = tuple(cur.surface)  # the step's plane kept as it is, not re-constructed
    steps = list(plan.steps)
    steps[j] = dataclasses.replace(cur, foot=pivot, cop=(0.0, 0.0))
    return dataclasses.replace(plan, steps=tuple(steps),
                               keyframes=dataclasses.replace(kf, foot_x=tuple(fx),
                                                             surfaces=tuple(surf)))


def divergent_error(plan: Plan, step: int, t: float, start: Sequence[float]
                    ) -> tuple[float, float] | None:
    """How far the disturbed state's divergent component ξ = p + ṗ/ω is ahead of the plan's
    (sagittal, lateral) [m], with step k's ω; None when step k is not in the plan.

    Args:
        plan: The plan in effect.
        step: Current step index k.
        t: Time of the disturbed state [s].
        start: The disturbed CoM state (x, y, z, ẋ, ẏ, ż) [m, m/s].
    """
    cur = next((st for st in plan.steps if st.index == step), None)
    if cur is None:
        return None
    s = np.asarray(start, float)
    p_nom, v_nom, _ = plan.com_at(t)
    e = (s[0:2] - p_nom[0:2]) + (s[3:5] - v_nom[0:2]) / cur.omega
    return float(e[0]), float(e[1])


def sagittal_pivot(plan: Plan, step: int, t: float, start: Sequence[float], toe: float,
                   heel: float) -> tuple[Plan, tuple[float, float]] | None:
    r"""The plan in effect with step k's pivot moved along the sole's length against a
    sagittal push (toe for a forward push, heel for a backward one), for the re-planning of
    step k to start from (as :func:`sole_pivot`, sagittal only).

    The sagittal divergent component ξ = x + ẋ/ω is ahead of the plan's by e; a pivot shift u
    zeroes its error at the landing for u = e e^{ωτ}/(e^{ωτ} − 1) (:func:`sole_pivot`), here
    clipped to [−heel, toe]. The CoM walks on over the moved pivot p only if ξ > p (behind p
    its orbital energy about p, ẋ² − ω² (x − p)², is then positive; ahead of p moving back, it
    turns before p); a shift that does not make that so is not returned.

    Args:
        plan: The plan in effect.
        step: Current step index k.
        t: Time of the disturbed state [s].
        start: The disturbed CoM state (x, y, z, ẋ, ẏ, ż) [m, m/s].
        toe: Largest forward shift of the pivot from the ankle [m] (≥ 0).
        heel: Largest backward shift [m] (≥ 0).

    Returns:
        (the plan with the moved pivot, u = (u_x, 0) [m]), or None when step k is not in the
        plan or its landing has passed, |u_x| < :data:`MIN_SAGITTAL_SHIFT`, foot k+1 would not
        stay ahead of the pivot, or the CoM does not pass over it.

    Raises:
        PlanningError: If a reach is negative.
    """
    if toe < 0 or heel < 0:
        raise PlanningError(f"sagittal_pivot: toe = {toe:g} m and heel = {heel:g} m must be "
                            ">= 0")
    found = _cancelling_shift(plan, step, t, start)
    if found is None:
        return None
    j, shift = found
    cur, s, w = plan.steps[j], np.asarray(start, float), plan.steps[j].omega
    u = float(np.clip(shift[0], -heel, toe))
    if abs(u) < MIN_SAGITTAL_SHIFT:
        return None
    p = cur.foot[0] + u
    if not s[0] + s[3] / w > p:
        return None  # ξ behind the pivot: the CoM turns back before it (or passes back over it)
    moved = _moved(plan, j, (u, 0.0))
    return None if moved is None else (moved, (u, 0.0))


def lateral_retimed_pivot(candidate: Plan, reference: Plan, step: int, t: float,
                          lateral: Sequence[float], reach: float) -> float:
    r"""The lateral pivot shift of step k that brings the lateral CoM to the reference plan's
    lateral switch position at the candidate's landing instant (a re-plan that lengthens or
    shortens step k re-times the lateral pendulum with the sole's lateral centre of pressure).

    The lateral flow about a pivot y_p for the time T = ζ_k − t left in the candidate's step k
    is y(T) = y_p + (y − y_p) cosh ωT + ẏ/ω sinh ωT (Eq. 4); y(T) = ȳ_s (the reference's switch
    y) gives y_p = (ȳ_s − y cosh ωT − ẏ/ω sinh ωT)/(1 − cosh ωT). Returned is y_p less the
    candidate's step-k pivot y, clipped to ±reach. (After a backward push that stops the CoM
    0.2 s longer over the stance foot, the point-foot pivot ends that step 0.14 m sideways at
    1 m/s; a pivot 15 mm toward the walking line turns the lateral CoM back in time.)

    Args:
        candidate: The re-plan (its step k's landing instant and pivot).
        reference: The plan in effect (its step k's lateral switch position).
        step: Current step index k.
        t: Time of the lateral state [s].
        lateral: The lateral CoM state (y [m], ẏ [m/s]) at t.
        reach: The largest lateral shift [m] (≥ 0).

    Raises:
        PlanningError: If step k is not in both plans or t is not before its landing.
    """
    cur = next((s for s in candidate.steps if s.index == step), None)
    ref = next((s for s in reference.steps if s.index == step), None)
    if cur is None or ref is None or not t < cur.t_end:
        raise PlanningError(f"lateral_retimed_pivot: step {step} is not in both plans with "
                            f"its landing after t = {t:.4f} s")
    w, big = cur.omega, cur.t_end - t
    ch, sh = np.cosh(w * big), np.sinh(w * big)
    y, yd = float(lateral[0]), float(lateral[1])
    if ch - 1.0 < 1e-9:
        return 0.0
    y_p = (ref.switch_state[1] - y * ch - yd / w * sh) / (1.0 - ch)
    return float(np.clip(y_p - cur.pivot[1], -reach, reach))


def with_pivot_y(plan: Plan, step: int, dy: float) -> Plan:
    """The plan with step k's foot (its PIPM pivot while planning) moved laterally by dy [m].

    Raises:
        PlanningError: If step k is not in the plan.
    """
    j = _position(plan, step, "with_pivot_y")
    cur = plan.steps[j]
    steps = list(plan.steps)
    steps[j] = dataclasses.replace(cur, foot=(cur.foot[0], cur.foot[1] + dy, cur.foot[2]))
    return dataclasses.replace(plan, steps=tuple(steps))


def next_apex_scaled(plan: Plan, step: int, scale: float, lo: float, hi: float) -> Plan:
    r"""The plan with the apex velocity of step k+1's keyframe scaled (within [lo, hi]), for
    Algorithm 1 to re-time the switch through it (Section 4.2's switching instant).

    Step k's curve through the disturbed state, ẋ² = E_k + ω² (x − p_k)², and step k+1's,
    ẋ² = ẋ_apex² + ω² (x − x_{k+1})², cross at the switch: after a backward push (E_k small)
    a lower ẋ_apex brings the crossing back from foot k+1 toward the plan's switch (the
    pre-impact pose within the legs' reach); after a forward push a higher one moves it on.

    Args:
        plan: The plan (its keyframes are what Algorithm 1 re-plans from).
        step: Current step index k.
        scale: Factor on step k+1's apex velocity [-] (> 0).
        lo: Smallest apex velocity allowed [m/s].
        hi: Largest apex velocity allowed [m/s].

    Raises:
        PlanningError: If step k is not in the plan with a keyframe after it, or scale ≤ 0.
    """
    if not scale > 0:
        raise PlanningError(f"next_apex_scaled: scale = {scale:g} must be > 0")
    j = next((i for i, st in enumerate(plan.steps) if st.index == step), None)
    kf = plan.keyframes
    if j is None or j + 1 >= len(kf.apex_velocity):
        raise PlanningError(f"next_apex_scaled: step {step} has no keyframe after it")
    av = list(kf.apex_velocity)
    av[j + 1] = float(np.clip(scale * av[j + 1], lo, hi))
    return dataclasses.replace(plan, keyframes=dataclasses.replace(kf, apex_velocity=tuple(av)))


def on_sole(plan: Plan, step: int, ankle: Sequence[float], cop: Sequence[float]) -> Plan:
    """A plan built from :func:`sole_pivot`'s plan with step k's foot back at the ankle and
    its pivot kept as the planned centre of pressure (``StepPlan.cop``); its CoM flow, landing
    instants and later feet are unchanged.

    Args:
        plan: The candidate (step k planned about the pivot).
        step: Current step index k.
        ankle: The stance ankle of step k [m] (3).
        cop: The pivot's offset from the ankle (sagittal, lateral) [m].

    Raises:
        PlanningError: If step k is not in the plan.
    """
    j = _position(plan, step, "on_sole")
    cur = plan.steps[j]
    foot = tuple(float(a) for a in ankle)
    steps = list(plan.steps)
    steps[j] = dataclasses.replace(cur, foot=foot, cop=(float(cop[0]), float(cop[1])))
    kf = plan.keyframes
    fx = list(kf.foot_x)
    k0 = len(fx) - len(plan.steps) - 1 + j  # the keyframes may start before the plan's steps
    if 0 <= k0 < len(fx):
        fx[k0] = foot[0]
    return dataclasses.replace(plan, steps=tuple(steps),
                               keyframes=dataclasses.replace(kf, foot_x=tuple(fx)))
