r"""Lyapunov stability analysis of the closed-loop hybrid tracking system (Section 5.3).

Continuous modes. With the input-output linearizing law and v = −K_P y − K_D ẏ, the output error
x_f = [y; ẏ] obeys ẋ_f = A x_f with (Eq. 12)

    A = [[0, I], [−K_P, −K_D]].

For A Hurwitz and any Q = Qᵀ ≻ 0 the Lyapunov equation AᵀP + PA = −Q has a unique P ≻ 0 and
V(x_f) = x_fᵀ P x_f satisfies (Eq. 13)

    c₁‖x_f‖² ≤ V ≤ c₂‖x_f‖²,   V̇ = −x_fᵀ Q x_f ≤ −c₃‖x_f‖²,

with c₁ = λ_min(P), c₂ = λ_max(P), c₃ = λ_min(Q). Then V̇ ≤ −(c₃/c₂) V, so

    ‖x_f(t)‖ ≤ √(c₂/c₁) e^{−(c₃/(2c₂)) (t − t₀)} ‖x_f(t₀)‖,

which is the bound used in Eq. 19 with the rate c₃/(2c₂). (Eq. 13 as printed writes
V̇ ≤ −c₃V; the rate c₃/(2c₂) of Eq. 19 belongs to the form V̇ ≤ −c₃‖x_f‖² used here, which is
the standard one [Khalil, Thm. 4.10]; with the printed form the rate would be c₃/2.)

Impacts. Eq. 19 bounds the post-impact errors over one step:

    ‖x_f|ₖ⁺‖ ≤ L_d √(c₂/c₁) e^{−(c₃/(2c₂))(ζ_k − T_{k−1})} (1 + e^{−(c₃/(2c₂))(T_k − ζ_k)}) ‖x_f|ₖ₋₁⁺‖,

so {V|ₖ⁺} decreases when the factor on the right is below 1. From a simulated run,
:func:`post_impact_analysis` evaluates V at every post-impact instant, estimates the reset map's
Lipschitz constants L_Δt (Eq. 16) and L_Δx (Eq. 17) by finite differences of a supplied reset map
Δ_{f,x}(t, x_f⁻) around each recorded impact, and says whether the sequence decreases.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from phasewalk.exceptions import PhasewalkError

__all__ = [
    "ImpactRecord",
    "LyapunovConstants",
    "PostImpactAnalysis",
    "closed_loop_matrix",
    "lyapunov_constants",
    "post_impact_analysis",
]


def closed_loop_matrix(kp: np.ndarray | float, kd: np.ndarray | float, m: int = 9) -> np.ndarray:
    """A of Eq. 12 for diagonal (or scalar) gains.

    Args:
        kp: K_P as a scalar, a length-m diagonal, or an m×m matrix [1/s²].
        kd: K_D likewise [1/s].
        m: Number of outputs (9 for the biped of Eq. 20).

    Returns:
        The 2m×2m matrix [[0, I], [−K_P, −K_D]].
    """
    kp_m = _gain_matrix(kp, m, "kp")
    kd_m = _gain_matrix(kd, m, "kd")
    return np.block([[np.zeros((m, m)), np.eye(m)], [-kp_m, -kd_m]])


def _gain_matrix(k: np.ndarray | float, m: int, name: str) -> np.ndarray:
    k = np.asarray(k, dtype=float)
    if k.ndim == 0:
        k = np.full(m, float(k))
    if k.ndim == 1:
        if k.shape != (m,):
            raise PhasewalkError(f"{name}: diagonal of length {k.shape[0]}, expected {m}")
        k = np.diag(k)
    if k.shape != (m, m) or not np.all(np.isfinite(k)):
        raise PhasewalkError(f"{name}: must be a finite {m}x{m} matrix, got shape {k.shape}")
    return k


@dataclass(frozen=True, slots=True)
class LyapunovConstants:
    """The Lyapunov function of Eq. 13 and its constants.

    Attributes:
        A: Closed-loop matrix of Eq. 12.
        P: Solution of AᵀP + PA = −Q; V(x) = xᵀPx.
        Q: The chosen positive-definite right-hand side.
        hurwitz: Whether every eigenvalue of A has negative real part.
        spectral_abscissa: max Re λ(A) [1/s].
        c1: λ_min(P).
        c2: λ_max(P).
        c3: λ_min(Q), so that V̇ ≤ −c₃‖x‖².
    """

    A: np.ndarray
    P: np.ndarray
    Q: np.ndarray
    hurwitz: bool
    spectral_abscissa: float
    c1: float
    c2: float
    c3: float

    @property
    def rate(self) -> float:
        """The exponential convergence rate c₃/(2c₂) of ‖x_f‖ in Eq. 19 [1/s]."""
        return self.c3 / (2.0 * self.c2)

    @property
    def overshoot(self) -> float:
        """The factor √(c₂/c₁) of the bound ‖x(t)‖ ≤ √(c₂/c₁) e^{−rate t} ‖x(0)‖ [-]."""
        return float(np.sqrt(self.c2 / self.c1))

    def V(self, x: np.ndarray) -> float:
        """V(x_f) = x_fᵀ P x_f."""
        x = np.asarray(x, dtype=float)
        return float(x @ self.P @ x)

    def step_contraction(self, zeta_k: float, t_prev: float, t_k: float, L_d: float) -> float:
        """The factor of Eq. 19 multiplying ‖x_f|ₖ₋₁⁺‖ for one step.

        Args:
            zeta_k: Nominal landing instant ζ_k [s].
            t_prev: Actual previous impact instant T_{k−1} [s].
            t_k: Actual impact instant T_k [s].
            L_d: Reset-map constant L_d of Eq. 19 [-].
        """
        r = self.rate
        return float(L_d * self.overshoot * np.exp(-r * (zeta_k - t_prev))
                     * (1.0 + np.exp(-r * (t_k - zeta_k))))


def lyapunov_constants(kp: np.ndarray | float, kd: np.ndarray | float, m: int = 9,
                       Q: np.ndarray | None = None) -> LyapunovConstants:
    """Hurwitz check, P from the Lyapunov equation and c₁, c₂, c₃ (Eqs. 12–13).

    Args:
        kp: K_P (scalar, diagonal or matrix) [1/s²].
        kd: K_D (scalar, diagonal or matrix) [1/s].
        m: Number of outputs.
        Q: Positive-definite right-hand side; identity when None.

    Raises:
        PhasewalkError: If A is not Hurwitz (no Lyapunov function of this form exists) or Q is
            not positive definite.
    """
    A = closed_loop_matrix(kp, kd, m)
    Q = np.eye(2 * m) if Q is None else np.asarray(Q, dtype=float)
    if Q.shape != (2 * m, 2 * m) or not np.allclose(Q, Q.T):
        raise PhasewalkError(f"Q: must be a symmetric {2 * m}x{2 * m} matrix")
    q_eig = np.linalg.eigvalsh(Q)
    if q_eig[0] <= 0:
        raise PhasewalkError(f"Q: must be positive definite, smallest eigenvalue {q_eig[0]:g}")
    abscissa = float(np.max(np.linalg.eigvals(A).real))
    if abscissa >= 0:
        raise PhasewalkError(
            f"gains kp, kd give a closed loop that is not Hurwitz (max Re λ(A) = {abscissa:g} "
            "1/s): must have positive-definite K_P and K_D")
    # scipy solves A X + X Aᴴ = Q'; with Aᵀ in place of A this is AᵀP + PA = −Q.
    P = scipy.linalg.solve_continuous_lyapunov(A.T, -Q)
    P = 0.5 * (P + P.T)
    p_eig = np.linalg.eigvalsh(P)
    return LyapunovConstants(A=A, P=P, Q=Q, hurwitz=True, spectral_abscissa=abscissa,
                             c1=float(p_eig[0]), c2=float(p_eig[-1]), c3=float(q_eig[0]))


@dataclass(frozen=True, slots=True)
class ImpactRecord:
    """What a simulated run recorded at one impact.

    Attributes:
        step: Index k of the step that ended [-].
        time: Actual impact instant T_k [s].
        nominal_time: Nominal landing instant ζ_k [s].
        x_minus: Output error x_f just before the impact.
        x_plus: Output error x_f just after the impact (references of the next step).
    """

    step: int
    time: float
    nominal_time: float
    x_minus: np.ndarray
    x_plus: np.ndarray


@dataclass(frozen=True, slots=True)
class PostImpactAnalysis:
    """The post-impact Lyapunov sequence of a run and the reset-map constants (Eqs. 14–19).

    Attributes:
        steps: Step indices k.
        V_plus: V|ₖ⁺ at each post-impact instant.
        V_minus: V|ₖ⁻ at each pre-impact instant.
        L_dt: Estimated L_Δt of Eq. 16 per impact (NaN where no reset map was given).
        L_dx: Estimated L_Δx of Eq. 17 per impact (NaN where no reset map was given).
        decreasing: Whether V|ₖ⁺ strictly decreases along the run.
        rate: c₃/(2c₂) of the gains [1/s].
    """

    steps: tuple[int, ...]
    V_plus: np.ndarray
    V_minus: np.ndarray
    L_dt: np.ndarray
    L_dx: np.ndarray
    decreasing: bool
    rate: float

    def table(self) -> str:
        """A plain-text table, one row per impact, and the verdict."""
        lines = [f"{'step':>4} {'V-':>12} {'V+':>12} {'L_dt':>10} {'L_dx':>10}"]
        for i, k in enumerate(self.steps):
            lines.append(f"{k:>4d} {self.V_minus[i]:>12.4e} {self.V_plus[i]:>12.4e} "
                         f"{self.L_dt[i]:>10.3g} {self.L_dx[i]:>10.3g}")
        verdict = "decreases" if self.decreasing else "does not decrease"
        lines.append(f"rate c3/(2 c2) = {self.rate:.4g} 1/s; post-impact V sequence {verdict}")
        return "\n".join(lines)


ResetMap = Callable[[float, np.ndarray], np.ndarray]


def post_impact_analysis(constants: LyapunovConstants, impacts: Sequence[ImpactRecord],
                         reset_map: ResetMap | None = None, dt: float = 1e-4,
                         dx: float = 1e-4, samples: int = 8, seed: int = 0) -> PostImpactAnalysis:
    """V at each post-impact instant and finite-difference reset-map constants.

    Args:
        constants: From :func:`lyapunov_constants` for the run's gains.
        impacts: The run's impacts in order.
        reset_map: Δ_{f,x}(t, x_f⁻) → x_f⁺ of Eq. 12, or None to skip the Lipschitz estimates.
        dt: Time perturbation for L_Δt [s].
        dx: Size of the state perturbations for L_Δx (relative to ‖x_f⁻‖, at least absolute).
        samples: Random directions per impact for L_Δx.
        seed: Seed of the directions.
    """
    rng = np.random.default_rng(seed)
    n = len(impacts)
    V_plus = np.array([constants.V(i.x_plus) for i in impacts])
    V_minus = np.array([constants.V(i.x_minus) for i in impacts])
    L_dt = np.full(n, np.nan)
    L_dx = np.full(n, np.nan)
    if reset_map is not None:
        for j, imp in enumerate(impacts):
            x0 = np.asarray(imp.x_minus, dtype=float)
            base = reset_map(imp.time, x0)
            L_dt[j] = np.linalg.norm(reset_map(imp.time + dt, x0) - base) / dt
            h = max(dx * np.linalg.norm(x0), dx)
            best = 0.0
            for _ in range(samples):
                d = rng.standard_normal(x0.shape)
                d *= h / np.linalg.norm(d)
                best = max(best, np.linalg.norm(reset_map(imp.time, x0 + d) - base) / h)
            L_dx[j] = best
    decreasing = bool(n >= 2 and np.all(np.diff(V_plus) < 0))
    return PostImpactAnalysis(steps=tuple(i.step for i in impacts), V_plus=V_plus,
                              V_minus=V_minus, L_dt=L_dt, L_dx=L_dx, decreasing=decreasing,
                              rate=constants.rate)
