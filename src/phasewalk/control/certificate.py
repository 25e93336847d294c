r"""The stability certificate of one run: Eqs. 15–19 evaluated on its own impacts, and a verdict.

For each impact k (T_0 = the run's start, x_f|₀⁺ its initial error) the report measures, in the
balanced norm ‖z‖ = ‖W x_f‖ of :func:`~phasewalk.control.stability.certifying_constants`:

* L_Δt (Eq. 16) and L_Δx (Eq. 17): the largest of ‖∂Δ/∂t‖, ‖∂Δ/∂x‖ at (ζ_k, x_f|ₖ⁻) and at
  (ζ_k, 0) and of the secants ‖Δ(T_k, x⁻) − Δ(ζ_k, x⁻)‖/|T_k − ζ_k| and
  ‖Δ(ζ_k, x⁻) − Δ(ζ_k, 0)‖/‖x⁻‖ (central differences of the run's reset map);
* L_Tx (Eq. 18) from the guard: the swing ankle lands when its height error y_z cancels the
  nominal height, so to first order T_k − ζ_k = −y_z/ṗ_z,sw(ζ_k) and
  L_Tx = 1/(√k_p,z |ṗ_z,sw(ζ_k)|) (a grazing touchdown makes it large);
* L_d = max(L_Δx, L_Δt L_Tx), so that Eqs. 15–18 give ‖x_f|ₖ⁺‖ ≤ L_d(‖x_f|ₖ⁻‖ + ‖x̃_f(ζ_k)‖)
  + δ_k, with δ_k = ‖Δ_{f,x}(ζ_k⁻, 0)‖ the (A2) residual (zero when (A2) holds exactly);
* c_k, the factor of Eq. 19 with this L_d, the run's T_{k−1}, ζ_k, T_k and the certified rate;
* e_k = ‖z_k⁻ − e^{Ã(T_k − T_{k−1})} z_{k−1}⁺‖: how far the run's continuous mode is from
  ẋ_f = A x_f (the sampled control, a re-plan, a push); Eq. 12 has e_k = 0;
* the bound b_k = c_k ‖z_{k−1}⁺‖ + 2 L_d e_k + δ_k that Eqs. 15–19 give for ‖z_k⁺‖ once e_k
  enters both pre-impact terms, and whether the run's ‖z_k⁺‖ respects it.

Verdict. ``certified`` (locally exponentially stable, Section 5.3): every c_k < 1, every b_k
holds on the run, and (A2) holds to ``a2_tolerance``; the post-impact errors then contract by
at least c_max per step, to within β/(1 − c_max) of zero (β = max 2L_d e_k + δ_k, the run's
floor). ``bounded``: the same, but the (A2) residual exceeds the tolerance, so the errors are
only ultimately bounded (the paper's "stable in the sense of Lyapunov" when Algorithm 2's cost
is not zero). ``not certified``: some c_k ≥ 1 (the report names the step and says how far L_d
exceeds the largest value its contraction admits) or some b_k fails on the run (the Lipschitz
estimates do not cover the states the run visited).
"""

from __future__ import annotations

import enum
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from phasewalk.control.stability import (
    ImpactRecord,
    LyapunovConstants,
    ResetMap,
    reset_lipschitz,
)
from phasewalk.exceptions import PhasewalkError

__all__ = ["StabilityReport", "StepCertificate", "Verdict", "stability_report", "unavailable"]

SWING_Z = 8
"""Row of the swing ankle's height in the outputs of Eq. 20."""


class Verdict(enum.Enum):
    """What the certificate concludes for a run (module docstring)."""

    CERTIFIED = "certified exponentially stable"
    BOUNDED = "bounded"
    NOT_CERTIFIED = "not certified"


@dataclass(frozen=True, slots=True)
class StepCertificate:
    """Eqs. 15–19 at one impact, in the balanced norm (module docstring).

    Attributes:
        step: Step index k that ended.
        t_prev: T_{k−1} (the run's start for the first step) [s].
        zeta: ζ_k [s].
        time: T_k [s].
        norm_prev: ‖z_{k−1}⁺‖ [m/s].
        norm_minus: ‖z_k⁻‖ [m/s].
        norm_plus: ‖z_k⁺‖ [m/s].
        L_dt: L_Δt [m/s²].
        L_dx: L_Δx [-].
        L_tx: L_Tx [s/(m/s)].
        L_d: max(L_Δx, L_Δt L_Tx) [-].
        contraction: c_k of Eq. 19 [-].
        a2_residual: δ_k = ‖Δ_{f,x}(ζ_k⁻, 0)‖ [m/s].
        flow_residual: e_k [m/s].
        bound: b_k = c_k ‖z_{k−1}⁺‖ + 2 L_d e_k + δ_k [m/s].
        V_plus: V|ₖ⁺ [-].
    """

    step: int
    t_prev: float
    zeta: float
    time: float
    norm_prev: float
    norm_minus: float
    norm_plus: float
    L_dt: float
    L_dx: float
    L_tx: float
    L_d: float
    contraction: float
    a2_residual: float
    flow_residual: float
    bound: float
    V_plus: float

    @property
    def holds(self) -> bool:
        """Whether the run's ‖z_k⁺‖ respects the bound b_k."""
        return self.norm_plus <= self.bound

    @property
    def allowed_L_d(self) -> float:
        """The largest L_d for which this step's factor stays below 1 [-]."""
        return self.L_d / self.contraction if self.contraction > 0 else np.inf


@dataclass(frozen=True, slots=True)
class StabilityReport:
    """The stability certificate of one run.

    Attributes:
        verdict: The conclusion.
        reason: One line: why (for ``not certified``: the failing term and by how much).
        pole: Slowest closed-loop pole, max Re λ(A) [1/s].
        rate: Certified rate c₃/2 of ‖x_f‖ [1/s].
        overshoot: √(c₂/c₁) [-].
        shift: α of the shifted Lyapunov equation that chose Q [1/s].
        step_time: Step duration the shift was chosen for [s].
        a2_tolerance: Largest (A2) residual counted as (A2) met [m/s].
        steps: Per impact.
        V_decreasing: Whether the post-impact V sequence strictly decreases.
    """

    verdict: Verdict
    reason: str
    pole: float
    rate: float
    overshoot: float
    shift: float
    step_time: float
    a2_tolerance: float
    steps: tuple[StepCertificate, ...]
    V_decreasing: bool

    @property
    def contraction_max(self) -> float:
        """max_k c_k [-] (NaN without impacts)."""
        return max((s.contraction for s in self.steps), default=float("nan"))

    @property
    def a2_residual_max(self) -> float:
        """max_k δ_k [m/s] (NaN without impacts)."""
        return max((s.a2_residual for s in self.steps), default=float("nan"))

    @property
    def flow_residual_max(self) -> float:
        """max_k e_k [m/s] (NaN without impacts)."""
        return max((s.flow_residual for s in self.steps), default=float("nan"))

    @property
    def ultimate_bound(self) -> float:
        """β/(1 − c_max), β = max_k (2 L_d e_k + δ_k): where the errors settle [m/s]."""
        c = self.contraction_max
        if not self.steps or not c < 1:
            return float("inf")
        beta = max(2 * s.L_d * s.flow_residual + s.a2_residual for s in self.steps)
        return beta / (1 - c)

    def as_dict(self) -> dict[str, float | str]:
        """Scalars for logging (e.g. as a recording's text or scalar entries)."""
        return {"verdict": self.verdict.value, "reason": self.reason, "pole": self.pole,
                "rate": self.rate, "overshoot": self.overshoot, "shift": self.shift,
                "contraction_max": self.contraction_max,
                "a2_residual_max": self.a2_residual_max,
                "flow_residual_max": self.flow_residual_max,
                "ultimate_bound": self.ultimate_bound,
                "L_d_max": max((s.L_d for s in self.steps), default=float("nan")),
                "V_decreasing": float(self.V_decreasing)}

    def table(self) -> str:
        """A plain-text table, one row per impact, then the verdict with its numbers."""
        lines = [f"stability (Eq. 19, balanced norm): pole {self.pole:.4g} 1/s, certified rate "
                 f"{self.rate:.4g} 1/s (shift {self.shift:.4g} for steps of "
                 f"{self.step_time:.3f} s), overshoot {self.overshoot:.4g}",
                 f"{'step':>4} {'|z+| [m/s]':>11} {'bound':>10} {'L_dt':>8} {'L_dx':>7} "
                 f"{'L_Tx':>7} {'L_d':>8} {'c_k':>9} {'A2 res':>9} {'e_k':>9}"]
        for s in self.steps:
            lines.append(f"{s.step:>4d} {s.norm_plus:>11.4g} {s.bound:>10.4g} {s.L_dt:>8.3g} "
                         f"{s.L_dx:>7.3g} {s.L_tx:>7.3g} {s.L_d:>8.3g} {s.contraction:>9.3g} "
                         f"{s.a2_residual:>9.3g} {s.flow_residual:>9.3g}")
        lines.append(f"verdict: {self.verdict.value}: {self.reason}")
        return "\n".join(lines)


def stability_report(constants: LyapunovConstants, impacts: Sequence[ImpactRecord],
                     reset_map: ResetMap, initial: tuple[float, np.ndarray],
                     guard_speeds: Sequence[float], *, step_time: float = float("nan"),
                     a2_tolerance: float = 0.02, dx: float = 1e-6, dt: float = 1e-6
                     ) -> StabilityReport:
    """Evaluate Eqs. 15–19 on a run's impacts and conclude (module docstring).

    Args:
        constants: From :func:`~phasewalk.control.stability.certifying_constants`.
        impacts: The run's impacts in order.
        reset_map: The run's Δ_{f,x}(t, x_f⁻).
        initial: (T_0, x_f(T_0)): the run's start and initial output error.
        guard_speeds: ṗ_z of the landing swing ankle's reference at each ζ_k [m/s].
        step_time: The step duration the constants were chosen for (reported) [s].
        a2_tolerance: Largest ‖Δ_{f,x}(ζ_k⁻, 0)‖ counted as (A2) met [m/s] (2 cm/s: the flat
            walk's Algorithm 2 leaves 8–10 mm/s in the balanced norm, the uneven walk's terrain
            steps up to 0.18 m/s).
        dx: Central-difference step in balanced coordinates.
        dt: Central-difference step in time [s].

    Raises:
        PhasewalkError: If guard_speeds does not have one entry per impact or a2_tolerance is
            negative.
    """
    if len(guard_speeds) != len(impacts):
        raise PhasewalkError(f"guard_speeds: {len(guard_speeds)} entries, expected one per "
                             f"impact ({len(impacts)})")
    if not a2_tolerance >= 0:
        raise PhasewalkError(f"a2_tolerance = {a2_tolerance!r}: must be >= 0 [m/s]")
    W = constants.W
    norm = constants.norm
    t_prev, x_prev = initial[0], np.asarray(initial[1], dtype=float)
    rows = []
    for imp, speed in zip(impacts, guard_speeds, strict=True):
        z, x_m = imp.nominal_time, np.asarray(imp.x_minus, dtype=float)
        at_zero = reset_map(z, np.zeros_like(x_m))
        at_minus = reset_map(z, x_m)
        lt_x, lx_x = reset_lipschitz(reset_map, constants, z, x_m, dx=dx, dt=dt)
        lt_0, lx_0 = reset_lipschitz(reset_map, constants, z, np.zeros_like(x_m), dx=dx, dt=dt)
        l_dt, l_dx = max(lt_x, lt_0), max(lx_x, lx_0)
        if abs(imp.time - z) > 10 * dt:
            l_dt = max(l_dt, norm(reset_map(imp.time, x_m) - at_minus) / abs(imp.time - z))
        if norm(x_m) > 10 * dx:
            l_dx = max(l_dx, norm(at_minus - at_zero) / norm(x_m))
        w_z = W[SWING_Z, SWING_Z]
        l_tx = 1.0 / (w_z * abs(speed)) if speed != 0 else np.inf
        l_d = max(l_dx, l_dt * l_tx)
        c_k = constants.step_contraction(z, t_prev, imp.time, l_d)
        flow = scipy.linalg.expm(constants.A * (imp.time - t_prev)) @ x_prev
        e_k = norm(x_m - flow)
        delta = norm(at_zero)
        rows.append(StepCertificate(
            step=imp.step, t_prev=t_prev, zeta=z, time=imp.time, norm_prev=norm(x_prev),
            norm_minus=norm(x_m), norm_plus=norm(imp.x_plus), L_dt=l_dt, L_dx=l_dx,
            L_tx=l_tx, L_d=l_d, contraction=c_k, a2_residual=delta, flow_residual=e_k,
            bound=c_k * norm(x_prev) + 2 * l_d * e_k + delta, V_plus=constants.V(imp.x_plus)))
        t_prev, x_prev = imp.time, np.asarray(imp.x_plus, dtype=float)
    verdict, reason = _verdict(rows, a2_tolerance)
    v_plus = [s.V_plus for s in rows]
    return StabilityReport(verdict=verdict, reason=reason, pole=constants.spectral_abscissa,
                           rate=constants.rate, overshoot=constants.overshoot,
                           shift=constants.shift, step_time=step_time,
                           a2_tolerance=a2_tolerance, steps=tuple(rows),
                           V_decreasing=bool(len(v_plus) >= 2 and np.all(np.diff(v_plus) < 0)))


def unavailable(constants: LyapunovConstants, reason: str, step_time: float = float("nan"),
                a2_tolerance: float = 0.02) -> StabilityReport:
    """A ``not certified`` report without impacts, saying why Eq. 19 could not be evaluated."""
    return StabilityReport(verdict=Verdict.NOT_CERTIFIED, reason=reason,
                           pole=constants.spectral_abscissa, rate=constants.rate,
                           overshoot=constants.overshoot, shift=constants.shift,
                           step_time=step_time, a2_tolerance=a2_tolerance, steps=(),
                           V_decreasing=False)


def _verdict(rows: list[StepCertificate], a2_tolerance: float) -> tuple[Verdict, str]:
    if not rows:
        return Verdict.NOT_CERTIFIED, "no impact to evaluate Eq. 19 on"
    worst = max(rows, key=lambda s: s.contraction)
    if worst.contraction >= 1:
        term = (f"L_dt·L_Tx = {worst.L_dt:.3g}·{worst.L_tx:.3g}" if worst.L_d > worst.L_dx
                else f"L_dx = {worst.L_dx:.3g}")
        return Verdict.NOT_CERTIFIED, (
            f"step {worst.step}: Eq. 19 factor c = {worst.contraction:.3g} >= 1: L_d = "
            f"{worst.L_d:.3g} ({term}) is {worst.contraction:.3g} times too large; the step's "
            f"contraction over {worst.zeta - worst.t_prev:.3f} s admits L_d < "
            f"{worst.allowed_L_d:.3g}")
    broken = [s for s in rows if not s.holds]
    if broken:
        b = max(broken, key=lambda s: s.norm_plus / s.bound)
        return Verdict.NOT_CERTIFIED, (
            f"step {b.step}: |z+| = {b.norm_plus:.3g} m/s exceeds the Eq. 15-19 bound "
            f"{b.bound:.3g} by {b.norm_plus - b.bound:.3g} m/s: the Lipschitz estimates do "
            f"not hold on the run's states")
    c = worst.contraction
    beta = max(2 * s.L_d * s.flow_residual + s.a2_residual for s in rows)
    delta = max(s.a2_residual for s in rows)
    flow = max(s.flow_residual for s in rows)
    floor = (f"post-impact errors contract by c_max = {c:.3g} per step to within "
             f"{beta / (1 - c):.3g} m/s (max L_d = {max(s.L_d for s in rows):.3g}, "
             f"(A2) residual {delta:.3g} m/s, flow residual {flow:.3g} m/s)")
    if delta > a2_tolerance:
        return Verdict.BOUNDED, (f"(A2) residual {delta:.3g} m/s exceeds {a2_tolerance:.3g}"
                                 f" m/s; {floor}")
    return Verdict.CERTIFIED, floor
