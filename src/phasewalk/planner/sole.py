r"""Re-planning on the sole: step k's PIPM pivot moved on the stance sole against a push.

The robot's stance foot is a sole with ankle torque, not a point: a constant centre of pressure
u on the sole is Eq. 4 about the pivot foot + u (``StepPlan.cop``, ``StepPlan.pivot``; the
plan's CoM flow, the references and the automaton use the pivot, the legs the ankle).
:func:`sole_pivot` chooses u against the disturbance and returns the plan in effect with step
k's foot at the pivot, for the re-planning NLP, Algorithm 1 and the lateral capture
(:mod:`phasewalk.planner.recapture`) to plan about; :func:`on_sole` puts the ankle back under a
candidate built from it (:mod:`phasewalk.sim.candidates`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from phasewalk.exceptions import PlanningError
from phasewalk.planner.keyframes import Plan

__all__ = ["on_sole", "sole_pivot"]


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
    j = next((i for i, st in enumerate(plan.steps) if st.index == step), None)
    if j is None or not t < plan.steps[j].t_end:
        return None
    cur = plan.steps[j]
    s = np.asarray(start, float)
    p_nom, v_nom, _ = plan.com_at(t)
    w = cur.omega
    e = (s[0:2] - p_nom[0:2]) + (s[3:5] - v_nom[0:2]) / w
    grow = np.exp(w * (cur.t_end - t))
    lim = np.asarray(reach, float)
    u = np.clip(e * grow / (grow - 1.0), -lim, lim)
    if np.all(np.abs(u) < 1e-3):
        return None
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
    moved = dataclasses.replace(plan, steps=tuple(steps),
                                keyframes=dataclasses.replace(kf, foot_x=tuple(fx),
                                                              surfaces=tuple(surf)))
    return moved, (float(u[0]), float(u[1]))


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
    j = next((i for i, st in enumerate(plan.steps) if st.index == step), None)
    if j is None:
        raise PlanningError(f"on_sole: step {step} is not in the plan")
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
