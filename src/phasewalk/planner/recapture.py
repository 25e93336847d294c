r"""Lateral foot placement re-planned from the disturbed CoM state (capture over several steps).

Algorithm 1 places each lateral foot so that the CoM crosses the walking line at the next
switch (:func:`~phasewalk.planner.lateral_placement`). From a pushed state that rule keeps the
push's lateral speed for ever: starting on the line with ẏ_0 it returns ẏ(T) = −ẏ_0, so every
later step is as much wider (or narrower, down to a foot on the wrong side of the line) as the
push made the first. It cannot bring the lateral CoM back to the plan's lateral orbit, which
needs two conditions (y and ẏ at a switch) and a single foot gives one.

:func:`recapture_lateral` re-places the lateral feet k+1 .. N+1 of a plan (the sagittal
timing, ω and surfaces of its steps kept) so that the lateral CoM, flowing by the PIPM (Eq. 4)
about them from the disturbed lateral state at t, returns to the lateral orbit of a reference
plan (the plan in effect) at the switches: the step widths w_j = side_j (y_j − y_{j−1}) are the
unknowns of a bounded linear least-squares problem,

    min Σ_j λ_j ‖(y_sw,j − ȳ_sw,j, (ẏ_sw,j − ẏ̄_sw,j)/ω_j)‖² + μ Σ_j (w_j − w̄_j)²,
    w_min ≤ w_j ≤ w_max,

with the switch states affine in w (the lateral flow of a step is
(y, ẏ)(T) = A (y, ẏ)(0) + b y_foot, A = [[cosh ωT, sinh ωT/ω], [ω sinh ωT, cosh ωT]],
b = (1 − cosh ωT, −ω sinh ωT)), λ_j smaller at the first switch foot k+1 decides (catching the
whole push in one step asks for the widest step) and μ a small pull to the reference widths
w̄. The width bounds keep every foot on its own side of the previous one (no crossing) and the
hip roll within reach; foot k+1's lateral move is further bounded by what the swing leg can
still cover before it lands (the re-planning NLP's swing-reach row, laterally). The feet's x, z,
the landing instants and the sagittal states are the plan's; the lateral parts of the steps'
start and switch states, and z, ż on their surfaces, are recomputed along the new flow.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np
from scipy.optimize import lsq_linear

from phasewalk.exceptions import PlanningError
from phasewalk.planner.keyframes import Keyframes, Plan, StepPlan, plan_from_state
from phasewalk.planner.replan import ReplanSolver
from phasewalk.problem import Planner, Replanning, Stance

__all__ = ["FIRST_WEIGHT", "MIN_SWITCH_MARGIN", "WIDTH_PULL", "advanced_keyframes",
           "capture_replan", "ground_foothold", "lateral_flow", "recapture_lateral"]

FIRST_WEIGHT = 0.1
"""λ of the first switch foot k+1 decides (the later ones weigh 1) [-]."""
WIDTH_PULL = 0.01
"""μ, the pull of each width towards the reference plan's [-]."""
PLACEHOLDER_SPEED = 1.0
"""Lateral CoM speed of the placeholder start given to Algorithm 1 when the footholds are kept
[m/s] (its lateral feet are replaced)."""


MIN_SWITCH_MARGIN = 0.02
"""How far ahead of the stance foot an advanced switch must fall [m] (the switch lies between
the feet)."""


def ground_foothold(ground: np.ndarray, x: float, keep_off: float, lo: float = -np.inf,
                    hi: float = np.inf) -> tuple[float, float]:
    """Where a foot meant for x lands on the ground, (x, z) [m]: the ground is level patches,
    one per foothold of ``ground``, with a riser halfway between consecutive footholds (the
    simulated terrain, ``sim.mjcf.terrain_boxes``). The foot's centre keeps ``keep_off`` from
    every riser and stays within [lo, hi]; of those places, the one nearest x.

    Args:
        ground: Footholds (x, z) in walking order [m] (N×2).
        x: Where the foot is meant to land [m].
        keep_off: Least distance of the foot's centre from a riser [m] (half the sole and a
            margin).
        lo: Smallest x allowed [m].
        hi: Largest x allowed [m].

    Raises:
        PlanningError: If no patch has room for the foot within [lo, hi].
    """
    g = np.asarray(ground, float)
    g = g[np.argsort(g[:, 0], kind="stable")]
    risers = 0.5 * (g[1:, 0] + g[:-1, 0])
    starts = np.r_[-np.inf, risers + keep_off]
    ends = np.r_[risers - keep_off, np.inf]
    best: tuple[float, float, float] | None = None
    for a, b, z in zip(np.maximum(starts, lo), np.minimum(ends, hi), g[:, 1], strict=True):
        if a > b:
            continue
        c = float(np.clip(x, a, b))
        if best is None or abs(c - x) < best[0]:
            best = (abs(c - x), c, float(z))
    if best is None:
        raise PlanningError(f"no terrain patch has room for a foot between x = {lo:.4g} and "
                            f"{hi:.4g} m, {keep_off:.3g} m from the risers")
    return best[1], best[2]


def advanced_keyframes(plan: Plan, step: int, t: float, start: Sequence[float],
                       remaining: float, replanning: Replanning, *,
                       ground: np.ndarray | None = None, keep_off: float = 0.0) -> Keyframes:
    r"""The plan's keyframes from step k with foot k+1 moved so that, from the sagittal state
    at t, the switch (the landing of foot k+1) comes ``remaining`` seconds after t (a quicker
    step: Section 4.2's switching instant).

    The sagittal CoM flows by the PIPM about foot k (ω_k) for ``remaining``: (x_s, ẋ_s). Foot
    k+1 is placed where the curve of step k+1 (ω_{k+1}, apex velocity ẋ_apex) passes through
    that state before its apex, x_foot = x_s + √(ẋ_s² − ẋ_apex²)/ω_{k+1}, with ẋ_apex the
    keyframe's, lowered to 0.9 ẋ_s when the state is slower (the curve must still reach its
    apex); foot k+1 is then clipped to the step-length bounds (a CoM that will not be
    ``MIN_SWITCH_MARGIN`` ahead of foot k by then gets the shortest step). The later keyframes
    are kept; Algorithm 1 then puts the switch at the crossing of the curves, at
    t + ``remaining`` when foot k+1 was not clipped (ω_{k+1} follows the moved foot's
    constructed surface), later when it was. Over uneven ground (``ground``) the moved foot
    stands on a patch, at that patch's height, at least ``keep_off`` from a riser, where
    nearest the place asked for within the step-length bounds (:func:`ground_foothold`).

    Args:
        plan: The plan in effect.
        step: Current step index k.
        t: Time of the state [s].
        start: The CoM state (x, y, z, ẋ, ẏ, ż) at t [m, m/s].
        remaining: Time from t to the new switch [s] (> 0).
        replanning: Step-length bounds.
        ground: The terrain's footholds (x, z) [m] (N×2); None: foot k+1 keeps its height.
        keep_off: Least distance of the moved foot's centre from a riser [m].

    Returns:
        The keyframes k .. N (the landing target last).

    Raises:
        PlanningError: If step k is not in the plan or is its last, the CoM stops within that
            time, or no foot k+1 keeps both its step lengths within the bounds.
    """
    j = next((i for i, s in enumerate(plan.steps) if s.index == step), None)
    if j is None or j + 1 >= len(plan.steps):
        raise PlanningError(f"advanced switch: step {step} is not a step of the plan with a "
                            "step after it")
    if not remaining > 0:
        raise PlanningError(f"advanced switch: remaining time {remaining:.4g} s must be > 0")
    kf, cur, nxt = plan.keyframes, plan.steps[j], plan.steps[j + 1]
    s = np.asarray(start, float)
    w, f = cur.omega, cur.foot[0]
    ch, sh = np.cosh(w * remaining), np.sinh(w * remaining)
    xs = f + (s[0] - f) * ch + s[3] / w * sh
    xds = (s[0] - f) * w * sh + s[3] * ch
    if not xds > 0:
        raise PlanningError(f"advanced switch: step {step}'s CoM stops (ẋ = {xds:.4g} m/s) "
                            f"within {remaining:.3f} s")
    v = min(kf.apex_velocity[j + 1], 0.9 * xds)
    lo, hi = replanning.step_length_min, replanning.step_length_max
    after = kf.foot_x[j + 2] if j + 2 < len(kf.foot_x) else np.inf
    top = min(f + hi, after - lo)
    if top < f + lo:
        raise PlanningError(f"advanced switch: no foot {step + 1} between x = {f:.4g} and "
                            f"{after:.4g} m keeps both step lengths in [{lo:g}, {hi:g}] m")
    foot = (xs + np.sqrt(xds**2 - v**2) / nxt.omega if xs > f + MIN_SWITCH_MARGIN
            else f + lo)
    foot = float(np.clip(foot, f + lo, top))
    fx, av, fz = list(kf.foot_x[j:]), list(kf.apex_velocity[j:]), list(kf.terrain_height[j:])
    if ground is not None:
        try:
            foot, fz[1] = ground_foothold(ground, foot, keep_off, f + lo, top)
        except PlanningError as e:
            raise PlanningError(f"advanced switch: foot {step + 1}: {e}") from None
    fx[1], av[1] = foot, float(v)
    return Keyframes(tuple(fx), tuple(fz), tuple(av), kf.com_height[j:], kf.surfaces[j:])


def lateral_flow(omega: float, duration: float) -> tuple[np.ndarray, np.ndarray]:
    """(A, b) of one step's lateral PIPM flow: (y, ẏ)(T) = A (y, ẏ)(0) + b y_foot.

    Args:
        omega: ω of the step [1/s].
        duration: T [s].
    """
    ch, sh = np.cosh(omega * duration), np.sinh(omega * duration)
    return (np.array([[ch, sh / omega], [omega * sh, ch]]),
            np.array([1.0 - ch, -omega * sh]))


def _side(stance: Stance) -> float:
    return 1.0 if stance is Stance.LEFT else -1.0


def recapture_lateral(plan: Plan, reference: Plan, step: int, t: float,
                      lateral: Sequence[float], width_min: float, width_max: float, *,
                      swing_foot: Sequence[float] | None = None, swing_speed: float = np.inf
                      ) -> Plan:
    """``plan`` with its lateral feet after step k re-placed from the lateral CoM state at t
    (module docstring).

    Args:
        plan: The plan to re-place (its step ``step`` holds t; its sagittal parts are kept).
        reference: The plan whose lateral orbit (switch states, widths) is the target.
        step: Current step index k.
        t: Time of the lateral state [s].
        lateral: The lateral CoM state (y [m], ẏ [m/s]) at t.
        width_min: Smallest step width [m] (> 0: no crossing).
        width_max: Largest step width [m].
        swing_foot: The swing ankle's position now [m] (3), for foot k+1's reach; None: no
            reach bound.
        swing_speed: Average speed the swing ankle can sustain [m/s].

    Returns:
        The plan with new lateral feet, states and the landing target's y.

    Raises:
        PlanningError: If step k is not in ``plan``, or t is past its landing.
    """
    steps = list(plan.steps)
    j0 = next((i for i, s in enumerate(steps) if s.index == step), None)
    if j0 is None:
        raise PlanningError(f"recapture: step {step} is not in the plan (steps "
                            f"{steps[0].index}..{steps[-1].index})")
    cur = steps[j0]
    if not t < cur.t_end:
        raise PlanningError(f"recapture: t = {t:.4f} s is past step {step}'s landing "
                            f"{cur.t_end:.4f} s")
    ref = {s.index: s for s in reference.steps}
    later = steps[j0 + 1:]
    n = len(later) + 1  # widths of feet k+1 .. N and of the landing target N+1
    sides = [_side(s.stance) for s in later] + [_side(plan.next_stance)]
    feet_nom = [s.foot[1] for s in later] + [plan.next_foot[1]]
    ref_feet = [ref[s.index].foot[1] if s.index in ref else s.foot[1] for s in later] + \
        [reference.next_foot[1]]
    prev = [cur.foot[1], *ref_feet[:-1]]
    w_ref = np.array([sd * (f - p) for sd, f, p in zip(sides, ref_feet, prev, strict=True)])
    # y_j = y_k + Σ_{i ≤ j} side_i w_i: the feet are affine in w (Y = y_k + L w)
    low = np.tril(np.ones((n, n))) * np.array(sides)[None, :]
    lo = np.full(n, width_min)
    hi = np.full(n, width_max)
    if swing_foot is not None and later:
        nxt = later[0]
        left = cur.t_end - t
        dx = nxt.foot[0] - swing_foot[0]
        dz = nxt.foot[2] - swing_foot[2]
        r2 = (swing_speed * left) ** 2 - dx * dx - dz * dz
        r = float(np.sqrt(r2)) if r2 > 0 else 0.0
        # y_{k+1} within swing_foot_y ± r (at least the reference foot: it is on its way there)
        ylo = min(swing_foot[1] - r, feet_nom[0], ref_feet[0])
        yhi = max(swing_foot[1] + r, feet_nom[0], ref_feet[0])
        wa, wb = sorted((sides[0] * (ylo - cur.foot[1]), sides[0] * (yhi - cur.foot[1])))
        lo[0], hi[0] = max(lo[0], wa), min(hi[0], wb)
        if lo[0] > hi[0]:  # the bounds exclude each other: the reachable width nearest
            lo[0] = hi[0] = float(np.clip(sides[0] * (ref_feet[0] - cur.foot[1]), wa, wb))
    # switch states of steps k .. N: s_{j+1} = A_j s_j + b_j y_j, affine in w
    rows, rhs = [], []
    s_const = np.asarray(lateral, float)[:2].copy()
    s_lin = np.zeros((2, n))
    seq = [cur, *later]
    for i, s in enumerate(seq):
        t0 = t if s is cur else s.t_start
        a, b = lateral_flow(s.omega, s.t_end - t0)
        if i == 0:
            s_const, s_lin = a @ s_const + b * cur.foot[1], a @ s_lin
        else:
            s_const = a @ s_const + b * cur.foot[1]
            s_lin = a @ s_lin + np.outer(b, low[i - 1])
            target = ref.get(s.index)
            if target is None:
                continue
            lam = FIRST_WEIGHT if i == 1 else 1.0
            scale = np.array([1.0, 1.0 / s.omega])
            goal = np.array([target.switch_state[1], target.switch_state[4]])
            rows.append(np.sqrt(lam) * scale[:, None] * s_lin)
            rhs.append(np.sqrt(lam) * scale * (goal - s_const))
    mu = np.sqrt(WIDTH_PULL)
    rows.append(mu * np.eye(n))
    rhs.append(mu * w_ref)
    lo = np.minimum(lo, hi)
    if np.any(lo == hi):
        hi = np.where(lo == hi, hi + 1e-12, hi)
    sol = lsq_linear(np.vstack(rows), np.concatenate(rhs), bounds=(lo, hi), method="bvls")
    w = np.clip(sol.x, lo, hi)
    feet_y = cur.foot[1] + low @ w
    # rebuild the lateral parts of the steps' states along the new flow
    new_steps = list(steps[:j0])
    y = np.asarray(lateral, float)[:2]
    for i, s in enumerate(seq):
        fy = cur.foot[1] if i == 0 else float(feet_y[i - 1])
        if i == 0:
            # step k's start state: the lateral state at t flowed back to t_start
            a_back, b_back = lateral_flow(s.omega, s.t_start - t)
            start_y = a_back @ y + b_back * fy
        else:
            start_y = y
        a, b = lateral_flow(s.omega, s.t_end - (t if i == 0 else s.t_start))
        end_y = a @ y + b * fy
        new_steps.append(_with_lateral(s, fy, start_y, end_y))
        y = end_y
    foot_end = (plan.next_foot[0], float(feet_y[-1]), plan.next_foot[2])
    return dataclasses.replace(plan, steps=tuple(new_steps), next_foot=foot_end)


def _with_lateral(s: StepPlan, foot_y: float, start: np.ndarray, end: np.ndarray) -> StepPlan:
    """Step s with lateral foot y and lateral start/switch states (z, ż on its surface)."""
    a, b, c = s.surface

    def state(old: tuple[float, ...], lat: np.ndarray) -> tuple[float, ...]:
        x, xd = old[0], old[3]
        y, yd = float(lat[0]), float(lat[1])
        return (x, y, a * x + b * y + c, xd, yd, a * xd + b * yd)

    return dataclasses.replace(s, foot=(s.foot[0], foot_y, s.foot[2]),
                               start_state=state(s.start_state, start),
                               switch_state=state(s.switch_state, end))


def capture_replan(plan: Plan, planner: Planner, replanning: Replanning, t: float,
                   start: Sequence[float], step: int, *, solver: ReplanSolver | None = None,
                   swing_foot: Sequence[float] | None = None,
                   width_caps: Sequence[float] = (), switch_in: float | None = None,
                   ground: np.ndarray | None = None, keep_off: float = 0.0
                   ) -> tuple[list[tuple[float, Plan]], float]:
    """Re-plans whose lateral feet are re-placed from the disturbed lateral state
    (:func:`recapture_lateral`): the sagittal part from the sagittal state alone, by the
    re-planning NLP (``solver``) or, with None, by Algorithm 1 through the state with the plan
    in effect's keyframes (its footholds kept, its switches re-timed).

    Args:
        plan: The plan in effect.
        planner: Planner settings.
        replanning: Bounds (step widths, swing speed; ``solver``'s strategy and horizon).
        t: Time of the state [s].
        start: The disturbed CoM state (x, y, z, ẋ, ẏ, ż) [m, m/s].
        step: Current step index k.
        solver: The sagittal re-planning NLP, or None.
        swing_foot: The swing ankle's position now [m].
        width_caps: Largest step widths to place with [m], one plan each (below
            ``replanning.step_width_max``); empty: that bound alone.
        switch_in: Without ``solver``: land foot k+1 this long after t [s] (foot k+1 moved,
            :func:`advanced_keyframes`); None: the footholds kept.
        ground: The terrain's footholds (x, z) for the moved foot [m] (N×2).
        keep_off: Least distance of the moved foot's centre from a riser [m].

    Returns:
        (width cap, plan) per cap, and the NLP's cost (0 without it).

    Raises:
        PlanningError: The sagittal plan cannot be built from the state (ReplanError from the
            NLP).
    """
    s = np.asarray(start, float)
    p_nom, v_nom, _ = plan.com_at(t)
    sag = np.r_[s[0], p_nom[1], s[2], s[3], v_nom[1], s[5]]  # the lateral part undisturbed
    if solver is not None:
        settings = dataclasses.replace(replanning, strategy=solver.strategy,
                                       horizon=solver.horizon)
        result = solver.solve(plan, planner, settings, t, sag, step=step,
                              swing_foot=None if swing_foot is None else np.asarray(swing_foot))
        new, cost = result.plan, result.cost
    else:
        j = next(i for i, st in enumerate(plan.steps) if st.index == step)
        kf, cur = plan.keyframes, plan.steps[j]
        sub = (Keyframes(kf.foot_x[j:], kf.terrain_height[j:], kf.apex_velocity[j:],
                         kf.com_height[j:], kf.surfaces[j:]) if switch_in is None
               else advanced_keyframes(plan, step, t, s, switch_in, replanning,
                                       ground=ground, keep_off=keep_off))
        # Algorithm 1's lateral feet are replaced below; its lateral start is a placeholder
        # that keeps them on their sides whatever the new timing (on the line, moving towards
        # the next foot's side at PLACEHOLDER_SPEED; its lateral speed persists, see the module
        # docstring). The surfaces' b is kept, so the sagittal plan does not depend on it.
        side = 1.0 if cur.stance is Stance.LEFT else -1.0
        placeholder = np.r_[s[0], plan.y_line, s[2], s[3], -side * PLACEHOLDER_SPEED, s[5]]
        new = dataclasses.replace(
            plan_from_state(planner, sub, placeholder, t, first_index=step,
                            first_stance=cur.stance, first_foot_y=cur.foot[1]),
            y_line=plan.y_line)
        cost = 0.0
    lateral = (s[1], s[4])
    caps = sorted({min(c, replanning.step_width_max) for c in width_caps}
                  or {replanning.step_width_max}, reverse=True)
    out: list[tuple[float, Plan]] = []
    for c in caps:
        if out and _widest(out[-1][1], step) <= c + 1e-9:
            continue  # the wider cap's placement is within this one: the same plan
        out.append((c, recapture_lateral(new, plan, step, t, lateral, replanning.step_width_min,
                                         c, swing_foot=swing_foot,
                                         swing_speed=replanning.swing_speed_max)))
    return out, cost


def _widest(plan: Plan, step: int) -> float:
    """The widest step width of the feet after step k [m]."""
    feet = [s.foot[1] for s in plan.steps if s.index >= step] + [plan.next_foot[1]]
    return float(np.max(np.abs(np.diff(feet)))) if len(feet) > 1 else 0.0

