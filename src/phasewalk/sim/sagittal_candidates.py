r"""Sagittal re-plans on the sole: the candidates against a push along the walking direction.

Besides the candidates of :mod:`phasewalk.sim.candidates` built about a pivot moved toward the
toe or the heel (:func:`~phasewalk.planner.sole.sagittal_pivot`), the plan in effect's
footholds kept with step k+1's apex velocity scaled (:data:`APEX_SCALES`, lower after a
backward push; none after a forward one), so that Algorithm 1 re-times the switch through
the disturbed state where the legs can reach it (:func:`~phasewalk.planner.sole.
next_apex_scaled`), with lateral capture; and after a backward push (a heel pivot), step k
flowed about its pivot to the plan's switch position (:func:`~phasewalk.planner.sagittal.
flowed_switch_replan`: for the states Algorithm 1 cannot start from, a CoM ahead of the pivot
moving forward slowly or pushed back), step k+1 on its heel when the ankle alone would stop
it. Each re-times the lateral pendulum of step k with the sole's lateral centre of pressure
(:func:`~phasewalk.planner.sole.lateral_retimed_pivot`: a longer step k would otherwise end
far sideways) before the lateral capture.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import numpy as np

from phasewalk.exceptions import PhasewalkError
from phasewalk.planner.keyframes import Plan
from phasewalk.planner.recapture import capture_replan, recapture_lateral
from phasewalk.planner.sagittal import flowed_switch_replan
from phasewalk.planner.sole import lateral_retimed_pivot, next_apex_scaled, on_sole, with_pivot_y
from phasewalk.problem import Planner, Replanning

__all__ = ["APEX_SCALES", "apex_candidates", "flowed_candidates"]

APEX_SCALES = {-1: (1.0, 0.6, 0.3), 1: ()}
"""Factors on step k+1's apex velocity weighed after a backward (−1) and a forward (+1) push
[-]. None after a forward push: with (1, 1.4, 1.8) the lateral contrast of
``tests/test_replan_on_the_sole.py`` adopted ×1.8 on the toe in its follow-up re-plan and
fell at the knee; the toe-pivot candidates of :mod:`phasewalk.sim.candidates` take forward
pushes."""


def apex_candidates(plan: Plan, shifted: Plan, u: tuple[float, float], planner: Planner,
                    replanning: Replanning, t: float, start: Sequence[float], step: int,
                    swing_foot: Sequence[float], errors: list[str], width_caps: Sequence[float],
                    lateral_reach: float) -> Iterator[tuple[str, Plan]]:
    """(name, plan) of the footholds kept with step k+1's apex velocity scaled, planned about
    the moved pivot (``shifted``, offset ``u`` from the ankle) and put back on the ankle
    (:func:`~phasewalk.planner.sole.on_sole`); the direction of the push is the sign of u_x.

    Args:
        plan: The plan in effect (the lateral capture's reference).
        shifted: It with step k's foot at the pivot (:func:`~phasewalk.planner.sole.
            sagittal_pivot`).
        u: The pivot's offset from the ankle (sagittal, lateral) [m].
        planner: Planner settings.
        replanning: Bounds (apex velocities, step widths).
        t: Time of the disturbed state [s].
        start: The disturbed CoM state (x, y, z, ẋ, ẏ, ż) [m, m/s].
        step: Current step index k.
        swing_foot: The swing ankle's position now [m].
        errors: Where the reasons of the candidates that could not be built go.
        width_caps: Largest step widths of the lateral capture [m].
        lateral_reach: The largest lateral pivot shift of the re-timed lateral pendulum
            (:func:`~phasewalk.planner.sole.lateral_retimed_pivot`) [m].
    """
    ankle = next(s.foot for s in plan.steps if s.index == step)
    st = np.asarray(start, float)
    for scale in APEX_SCALES[int(np.sign(u[0]))]:
        name = (f"footholds kept, step {step + 1}'s apex velocity x{scale:g}, lateral pivot "
                "re-timed + lateral capture")
        try:
            scaled = next_apex_scaled(shifted, step, scale, replanning.apex_velocity_min,
                                      replanning.apex_velocity_max)
            plans, _ = capture_replan(scaled, planner, replanning, t, start, step,
                                      swing_foot=swing_foot, width_caps=width_caps)
            built = []
            for cap, new in plans:
                dy = lateral_retimed_pivot(new, plan, step, t, (st[1], st[4]), lateral_reach)
                if abs(dy) >= 1e-3:
                    new = recapture_lateral(with_pivot_y(new, step, dy), plan, step, t,
                                            (st[1], st[4]), replanning.step_width_min, cap,
                                            swing_foot=swing_foot,
                                            swing_speed=replanning.swing_speed_max)
                cop = (u[0], u[1] + dy)
                feet = [s.foot[1] for s in new.steps] + [new.next_foot[1]]
                if built and np.allclose(feet, built[-1][3], atol=1e-6):
                    continue  # a wider cap's placement is within this one: the same plan
                built.append((cap, cop, on_sole(new, step, ankle, cop), feet))
        except PhasewalkError as e:
            errors.append(f"{name} on the sole (u = {1e3 * u[0]:+.0f} mm): {e}")
            continue
        for cap, cop, new, _ in built:
            yield (f"{name} (widths ≤ {cap:.2f} m) on the sole (u = {1e3 * cop[0]:+.0f}, "
                   f"{1e3 * cop[1]:+.0f} mm)"), new


def flowed_candidates(plan: Plan, u: tuple[float, float], planner: Planner,
                      replanning: Replanning, t: float, start: Sequence[float], step: int,
                      swing_foot: Sequence[float], errors: list[str],
                      width_caps: Sequence[float], lateral_reach: float, heel: float,
                      min_swing: float) -> Iterator[tuple[str, Plan]]:
    """(name, plan) of step k flowed about the pivot ankle + u_x to the plan's switch position
    (:func:`~phasewalk.planner.sagittal.flowed_switch_replan`), its lateral pendulum re-timed
    and the lateral feet re-placed (per width cap), both ankles put back under their pivots;
    none when Algorithm 1 can start from the state (ẋ > 0 and a positive orbital energy about
    the pivot: :func:`apex_candidates` and the others cover it) or the CoM is behind the
    stance ankle.

    Args: as :func:`apex_candidates` (without ``shifted``), and
        heel: The largest heel shift of step k+1's pivot [m].
        min_swing: Least time the swing foot is left after the re-plan takes effect [s].
    """
    name = "step k flowed to the switch, lateral pivot re-timed + lateral capture"
    name = name.replace("step k", f"step {step}")
    st = np.asarray(start, float)
    lateral = (st[1], st[4])
    cur = next((s for s in plan.steps if s.index == step), None)
    if cur is None:
        return
    if st[3] > 0 and st[3] ** 2 - cur.omega**2 * (st[0] - cur.foot[0] - u[0]) ** 2 > 0:
        return  # Algorithm 1 starts from this state (the other candidates)
    if st[0] < cur.foot[0]:
        # behind the ankle the CoM crosses the whole foot slowly on the heel (step k 1.1 s
        # instead of 0.5 s at −x 31-44 % of the push map): adopted, those walks fell where
        # the walks without re-planning survive
        return
    try:
        flowed, u1 = flowed_switch_replan(plan, planner, replanning, t, start, step, u[0], heel,
                                          min_time=replanning.latency + min_swing)
        dy = lateral_retimed_pivot(flowed, plan, step, t, lateral, lateral_reach)
        moved = with_pivot_y(flowed, step, dy)
        ankle = next(s.foot for s in plan.steps if s.index == step)
        nxt_x = next(s.foot[0] for s in plan.steps if s.index == step + 1)
        out, last = [], None
        for cap in sorted(width_caps, reverse=True):
            lat = recapture_lateral(moved, plan, step, t, lateral, replanning.step_width_min,
                                    min(cap, replanning.step_width_max),
                                    swing_foot=swing_foot,
                                    swing_speed=replanning.swing_speed_max)
            feet = [s.foot[1] for s in lat.steps] + [lat.next_foot[1]]
            if last is not None and np.allclose(feet, last, atol=1e-6):
                continue
            last = feet
            f1 = next(s.foot for s in lat.steps if s.index == step + 1)
            new = on_sole(lat, step, ankle, (u[0], dy))
            new = on_sole(new, step + 1, (nxt_x, f1[1], f1[2]), (u1, 0.0))
            out.append((cap, new))
    except PhasewalkError as e:
        errors.append(f"{name} on the sole (u = {1e3 * u[0]:+.0f} mm): {e}")
        return
    for cap, new in out:
        yield (f"{name} (widths ≤ {cap:.2f} m) on the sole (u = {1e3 * u[0]:+.0f}, "
               f"{1e3 * dy:+.0f} mm; step {step + 1}: {1e3 * u1:+.0f} mm)"), new
