r"""The analytic recoverability bundle R against the measured push map.

Prediction. At phase x of step k the nominal CoM state has velocity ẋ and deviation σ₀ ≈ 0. A
sagittal jump Δ changes the velocity to ẋ + Δ and the deviation to

    σ = σ₀ + 2 ẋ Δ + Δ²,

so R (Eq. B2, :func:`~phasewalk.planner.bundles.sagittal_bundles`) predicts recovery without
re-planning for |σ₀ + 2ẋΔ + Δ²| ≤ ρ(x). The largest forward jump solves σ = ρ:
Δ₊ = −ẋ + √(ẋ² + ρ − σ₀); the largest backward one solves σ = −ρ:
Δ₋ = ẋ − √(ẋ² + σ₀ − ρ) (when ẋ² + σ₀ ≥ ρ; otherwise R's velocity condition bounds it). The
closed form is checked against ``sagittal_bundles`` itself (membership just inside and just
outside), and where they disagree — the positive-speed condition of R — the bound is bisected
on the Function's membership. Lateral pushes use R_y of
:func:`~phasewalk.planner.bundles.lateral_bundles` through the plan's automaton, bisected the
same way.

Comparison. R is a sufficient condition for recovery without re-planning, so it is compared
with the push map's ``off`` strategy: ``margin = measured − predicted`` > 0 means R is
conservative there by that much.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from phasewalk.planner.automaton import Automaton
from phasewalk.planner.bundles import sagittal_bundles
from phasewalk.planner.keyframes import Plan
from phasewalk.problem import Robustness
from phasewalk.robustness.push_cells import Direction, PushMap, Strategy

__all__ = ["BoundComparison", "RBound", "compare", "comparison_table", "nominal_time_at",
           "predicted_bound"]


@dataclass(frozen=True, slots=True)
class RBound:
    """R's largest recoverable jump at one push.

    Attributes:
        step: Step index k.
        at_x: Sagittal CoM position of the push [m].
        direction: Push direction.
        sign: +1 or −1.
        magnitude: Largest |Δ| for which the pushed nominal state stays in R [m/s].
        velocity: Nominal CoM velocity in the push direction there [m/s].
        sigma0: Nominal deviation σ₀ there [m²/s²].
        rho: Recoverability width ρ(x) there [m²/s²] (sagittal; NaN for lateral).
    """

    step: int
    at_x: float
    direction: Direction
    sign: int
    magnitude: float
    velocity: float
    sigma0: float
    rho: float


@dataclass(frozen=True, slots=True)
class BoundComparison:
    """R's prediction beside the measured limit of one push-map cell.

    Attributes:
        bound: R's prediction.
        measured: Largest survived magnitude without re-planning [m/s].
        capped: Whether the measurement hit the map's ``max`` (the true limit is larger).
        margin: measured − predicted [m/s]; > 0 where R is conservative.
    """

    bound: RBound
    measured: float
    capped: bool
    margin: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        b = self.bound
        return {"step": b.step, "at_x": b.at_x, "direction": b.direction.value,
                "sign": b.sign, "predicted": b.magnitude, "velocity": b.velocity,
                "sigma0": b.sigma0, "rho": b.rho, "measured": self.measured,
                "capped": self.capped, "margin": self.margin}


def nominal_time_at(nominal: Plan, step: int, x: float) -> float:
    """The time [s] at which the nominal CoM of step k passes x [m] (bisection on com_at)."""
    s = next(s for s in nominal.steps if s.index == step)
    lo, hi = s.t_start, s.t_end
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if float(nominal.com_at(mid)[0][0]) < x:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def _bisect(inside: Any, hi: float, iters: int = 50) -> float:
    """Largest d in [0, hi] with inside(d), assuming inside(0) and one boundary."""
    if inside(hi):
        return hi
    lo = 0.0
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        if inside(mid):
            lo = mid
        else:
            hi = mid
    return lo


def predicted_bound(nominal: Plan, robustness: Robustness, step: int, at_x: float,
                    direction: Direction, sign: int, cap: float = 5.0) -> RBound:
    """R's largest recoverable jump at a push (module docstring).

    Args:
        nominal: The nominal plan.
        robustness: ε, τ_max, d_max, ζ̄.
        step: Step index k.
        at_x: Sagittal CoM position of the push [m].
        direction: Push direction.
        sign: +1 or −1.
        cap: Largest magnitude considered [m/s].
    """
    auto = Automaton.from_plan(nominal, robustness)
    t = nominal_time_at(nominal, step, at_x)
    p, v, _ = nominal.com_at(t)
    state = np.r_[np.asarray(p, float), np.asarray(v, float)]
    row = np.array(auto.table.full())[auto.position(step)]
    xf, _, w, va, xs = (float(r) for r in row[:5])
    fn = sagittal_bundles()
    if direction is Direction.X:
        xd = float(state[3])
        out = fn(state[0], xd, xf, w, va, xs, auto.epsilon, auto.u_max, auto.recovery_phase,
                 auto.w_max)
        sigma0, rho = float(out[0]), float(out[2])

        def inside(d: float) -> bool:
            o = fn(state[0], xd + sign * d, xf, w, va, xs, auto.epsilon, auto.u_max,
                   auto.recovery_phase, auto.w_max)
            return bool(float(o[3]))

        if sign > 0:
            d = -xd + math.sqrt(max(xd**2 + rho - sigma0, 0.0))
        else:
            disc = xd**2 + sigma0 - rho
            d = xd - math.sqrt(disc) if disc >= 0 else cap
        d = min(max(d, 0.0), cap)
        if not (inside(d * (1 - 1e-9)) and (d >= cap or not inside(d * (1 + 1e-6) + 1e-9))):
            d = _bisect(inside, d)  # R's speed condition binds before |σ| = ρ
        return RBound(step, at_x, direction, sign, d, xd, sigma0, rho)
    yd = float(state[4])
    sig_y = auto.classify(t, state).sigma_lateral

    def inside_y(d: float) -> bool:
        s2 = state.copy()
        s2[4] += sign * d
        return auto.classify(t, s2).lateral.value <= 1

    return RBound(step, at_x, direction, sign, _bisect(inside_y, cap), yd, sig_y, float("nan"))


def compare(pmap: PushMap, nominal: Plan, robustness: Robustness) -> tuple[BoundComparison, ...]:
    """R's prediction beside the measured ``off`` limit at every cell of the map.

    Returns an empty tuple when the map has no ``off`` strategy.
    """
    out = []
    for c in pmap.cells:
        if c.strategy is not Strategy.OFF:
            continue
        b = predicted_bound(nominal, robustness, c.step, c.at_x, c.direction, c.sign,
                            cap=pmap.config.max_speed)
        out.append(BoundComparison(b, c.limit, c.first_failure is None,
                                   c.limit - b.magnitude))
    return tuple(out)


def comparison_table(rows: tuple[BoundComparison, ...]) -> str:
    """Plain-text table: predicted vs measured per push, and where R is conservative."""
    head = (f"{'step':>4} {'x [m]':>6} {'push':>4} {'v [m/s]':>8} {'rho':>7} "
            f"{'R [m/s]':>8} {'meas.':>7} {'margin':>7}  verdict")
    lines = ["R (analytic recoverability bundle) vs measured push limit without re-planning",
             head, "-" * len(head)]
    for r in rows:
        b = r.bound
        verdict = ("R conservative" if r.margin > 1e-9 else
                   "R optimistic" if r.margin < -1e-9 else "exact")
        meas = (">=" if r.capped else "") + f"{r.measured:.2f}"
        rho = "-" if math.isnan(b.rho) else f"{b.rho:.4f}"
        lines.append(f"{b.step:>4} {b.at_x:>6.3f} {('+' if b.sign > 0 else '-') + b.direction.value:>4} "
                     f"{b.velocity:>8.3f} {rho:>7} {b.magnitude:>8.3f} {meas:>7} "
                     f"{r.margin:>+7.3f}  {verdict}")
    return "\n".join(lines)
