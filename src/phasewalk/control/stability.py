r"""Lyapunov stability analysis of the closed-loop hybrid tracking system (Section 5.3).

Continuous modes. With the input-output linearizing law and v = −K_P y − K_D ẏ, the output error
x_f = [y; ẏ] obeys ẋ_f = A x_f with (Eq. 12)

    A = [[0, I], [−K_P, −K_D]].

For A Hurwitz and any Q = Qᵀ ≻ 0 the Lyapunov equation AᵀP + PA = −Q has a unique P ≻ 0 and
V(x_f) = x_fᵀ P x_f satisfies Eq. 13 as printed,

    c₁‖x_f‖² ≤ V ≤ c₂‖x_f‖²,   V̇ = −x_fᵀ Q x_f ≤ −c₃ V,

with c₁, c₂ the extreme eigenvalues of P and c₃ = λ_min(Q, P) the smallest generalized
eigenvalue of Q v = λ P v (the largest constant with Q ⪰ c₃ P). Then

    ‖x_f(t)‖ ≤ √(c₂/c₁) e^{−(c₃/2)(t − t₀)} ‖x_f(t₀)‖,

so the certified rate of ‖x_f‖ is c₃/2. (Eq. 19 as printed writes the rate c₃/(2c₂), which
belongs to the form V̇ ≤ −c₃‖x_f‖² [Khalil, Thm. 4.10]; with c₃ = λ_min(Q) there, c₃/(2c₂) ≤
λ_min(Q, P)/2, so the form used here is never worse. For Q = I both give 1/(2c₂).)

Which Q. With Q = I and the paper's gains (K_P = 400, K_D = 40, a double pole at −20 1/s)
the certified rate is 0.099 1/s: Eq. 19 then contracts nothing. :func:`certifying_constants`
chooses Q so that the rate comes close to the poles':

1. *Balanced coordinates.* Per output, z = (√k_p y, ẏ) [m/s or rad/s] turns the critically
   damped block into [[0, ω], [−ω, −2ω]] (ω = √k_p), whose two coordinates have the same
   scale; x_f = [y; ẏ] mixes metres and metres per second, and its Euclidean norm makes any
   quadratic bound pay the ratio k_p in its overshoot. Every norm of the analysis (c₁, c₂,
   the Lipschitz constants, ‖x_f‖) is ‖z‖ = ‖W x_f‖ with W = blockdiag(K_P^{1/2}, I); Eq. 19
   holds in any norm when all its constants are measured in it.
2. *Shifted Lyapunov equation.* For a shift 0 < α < s (s = −max Re λ(A)), P_z solves
   (Ã + αI)ᵀP_z + P_z(Ã + αI) = −I with Ã = W A W⁻¹; then P = Wᵀ P_z W solves AᵀP + PA = −Q for
   Q = Wᵀ(I + 2α P_z)W, and c₃ = 2α + 1/λ_max(P_z) > 2α: the rate exceeds α.
3. *The shift.* α → s drives the overshoot √(c₂/c₁) to infinity (the pole is a Jordan block),
   α → 0 the rate to 0; α minimizes the Eq. 19 factor √(c₂/c₁) e^{−(c₃/2) τ} over the
   shortest step duration τ of the plan (a bounded scalar search), the choice that makes Eq. 19
   certify with the largest reset constant L_d.

Impacts. Eq. 19 bounds the post-impact errors over one step:

    ‖x_f|ₖ⁺‖ ≤ L_d √(c₂/c₁) e^{−(c₃/2)(ζ_k − T_{k−1})} (1 + e^{−(c₃/2)(T_k − ζ_k)}) ‖x_f|ₖ₋₁⁺‖.

:func:`post_impact_analysis` evaluates V at every post-impact instant and the reset map's
Lipschitz constants L_Δt (Eq. 16) and L_Δx (Eq. 17) by central finite differences of a supplied
Δ_{f,x}(t, x_f⁻) (the full Jacobian, so L_Δx is its spectral norm, not a sampled lower bound);
:mod:`phasewalk.control.certificate` turns them into a verdict for a run.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.optimize

from phasewalk.exceptions import PhasewalkError

__all__ = [
    "ImpactRecord",
    "LyapunovConstants",
    "PostImpactAnalysis",
    "ResetMap",
    "balancing",
    "certifying_constants",
    "closed_loop_matrix",
    "lyapunov_constants",
    "post_impact_analysis",
    "reset_lipschitz",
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


def balancing(kp: np.ndarray | float, m: int = 9) -> np.ndarray:
    """W = blockdiag(K_P^{1/2}, I): balanced coordinates z = W x_f (module docstring).

    Args:
        kp: K_P (scalar, diagonal or symmetric positive-definite matrix) [1/s²].
        m: Number of outputs.

    Raises:
        PhasewalkError: If K_P is not symmetric positive definite.
    """
    kp_m = _gain_matrix(kp, m, "kp")
    eig, vec = np.linalg.eigh(0.5 * (kp_m + kp_m.T))
    if not np.allclose(kp_m, kp_m.T) or eig[0] <= 0:
        raise PhasewalkError(f"kp: must be symmetric positive definite, smallest eigenvalue "
                             f"{eig[0]:g}")
    root = (vec * np.sqrt(eig)) @ vec.T
    return scipy.linalg.block_diag(root, np.eye(m))


@dataclass(frozen=True, slots=True)
class LyapunovConstants:
    """The Lyapunov function of Eq. 13 and its constants.

    Attributes:
        A: Closed-loop matrix of Eq. 12.
        P: Solution of AᵀP + PA = −Q; V(x) = xᵀPx.
        Q: The positive-definite right-hand side.
        W: The norm's weight: every norm is ‖W x_f‖ (identity: the Euclidean norm of x_f).
        hurwitz: Whether every eigenvalue of A has negative real part.
        spectral_abscissa: max Re λ(A) [1/s].
        c1: λ_min of P in the W-norm (c₁‖Wx‖² ≤ V).
        c2: λ_max of P in the W-norm (V ≤ c₂‖Wx‖²).
        c3: λ_min(Q, P), so that V̇ ≤ −c₃ V [1/s].
        shift: The shift α of the Lyapunov equation (0 when Q was given) [1/s].
    """

    A: np.ndarray
    P: np.ndarray
    Q: np.ndarray
    W: np.ndarray
    hurwitz: bool
    spectral_abscissa: float
    c1: float
    c2: float
    c3: float
    shift: float = 0.0

    @property
    def rate(self) -> float:
        """The certified exponential rate c₃/2 of ‖x_f‖ [1/s]."""
        return 0.5 * self.c3

    @property
    def overshoot(self) -> float:
        """The factor √(c₂/c₁) of ‖x(t)‖ ≤ √(c₂/c₁) e^{−rate t} ‖x(0)‖ [-]."""
        return float(np.sqrt(self.c2 / self.c1))

    def V(self, x: np.ndarray) -> float:
        """V(x_f) = x_fᵀ P x_f."""
        x = np.asarray(x, dtype=float)
        return float(x @ self.P @ x)

    def norm(self, x: np.ndarray) -> float:
        """‖W x_f‖, the norm of every bound."""
        return float(np.linalg.norm(self.W @ np.asarray(x, dtype=float)))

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


def _hurwitz(A: np.ndarray) -> float:
    abscissa = float(np.max(np.linalg.eigvals(A).real))
    if abscissa >= 0:
        raise PhasewalkError(
            f"gains kp, kd give a closed loop that is not Hurwitz (max Re λ(A) = {abscissa:g} "
            "1/s): must have positive-definite K_P and K_D")
    return abscissa


def _constants(A: np.ndarray, P: np.ndarray, Q: np.ndarray, W: np.ndarray, abscissa: float,
               shift: float) -> LyapunovConstants:
    P = 0.5 * (P + P.T)
    w_inv = np.linalg.inv(W)
    p_eig = np.linalg.eigvalsh(w_inv.T @ P @ w_inv)
    c3 = float(np.min(scipy.linalg.eigvalsh(0.5 * (Q + Q.T), P)))
    return LyapunovConstants(A=A, P=P, Q=Q, W=W, hurwitz=True, spectral_abscissa=abscissa,
                             c1=float(p_eig[0]), c2=float(p_eig[-1]), c3=c3, shift=shift)


def lyapunov_constants(kp: np.ndarray | float, kd: np.ndarray | float, m: int = 9,
                       Q: np.ndarray | None = None) -> LyapunovConstants:
    """Hurwitz check, P from AᵀP + PA = −Q and c₁, c₂, c₃ in the Euclidean norm (Eqs. 12–13).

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
    abscissa = _hurwitz(A)
    # scipy solves A X + X Aᴴ = Q'; with Aᵀ in place of A this is AᵀP + PA = −Q.
    P = scipy.linalg.solve_continuous_lyapunov(A.T, -Q)
    return _constants(A, P, Q, np.eye(2 * m), abscissa, 0.0)


def _shifted(A: np.ndarray, W: np.ndarray, alpha: float, abscissa: float) -> LyapunovConstants:
    n = A.shape[0]
    w_inv = np.linalg.inv(W)
    a_z = W @ A @ w_inv + alpha * np.eye(n)
    p_z = scipy.linalg.solve_continuous_lyapunov(a_z.T, -np.eye(n))
    p_z = 0.5 * (p_z + p_z.T)
    P = W.T @ p_z @ W
    Q = W.T @ (np.eye(n) + 2.0 * alpha * p_z) @ W
    return _constants(A, P, 0.5 * (Q + Q.T), W, abscissa, alpha)


def certifying_constants(kp: np.ndarray | float, kd: np.ndarray | float, step_time: float,
                         m: int = 9) -> LyapunovConstants:
    """P and Q chosen so that Eq. 19 contracts as much as the gains allow (module docstring).

    Args:
        kp: K_P (scalar, diagonal or symmetric matrix) [1/s²].
        kd: K_D likewise [1/s].
        step_time: Shortest step duration τ the factor is minimized for [s].
        m: Number of outputs.

    Returns:
        The constants in the balanced norm ‖W x_f‖, with the shift α that minimizes
        √(c₂/c₁) e^{−(c₃/2) τ}.

    Raises:
        PhasewalkError: If the loop is not Hurwitz or step_time is not positive.
    """
    if not np.isfinite(step_time) or step_time <= 0:
        raise PhasewalkError(f"step_time = {step_time!r}: must be a positive duration [s]")
    A = closed_loop_matrix(kp, kd, m)
    abscissa = _hurwitz(A)
    W = balancing(kp, m)
    s = -abscissa

    def log_factor(alpha: float) -> float:
        c = _shifted(A, W, alpha, abscissa)
        return float(np.log(c.overshoot) - c.rate * step_time)

    best = scipy.optimize.minimize_scalar(log_factor, bounds=(1e-3 * s, (1 - 1e-4) * s),
                                          method="bounded", options={"xatol": 1e-6 * s})
    return _shifted(A, W, float(best.x), abscissa)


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


ResetMap = Callable[[float, np.ndarray], np.ndarray]


def reset_lipschitz(reset_map: ResetMap, constants: LyapunovConstants, t: float,
                    x: np.ndarray, dx: float = 1e-6, dt: float = 1e-6) -> tuple[float, float]:
    """‖∂Δ/∂t‖ and ‖∂Δ/∂x‖₂ of a reset map at (t, x), in the constants' norm.

    Central differences: one pair per state coordinate (the full Jacobian, whose spectral norm
    in the W-norm is ‖W J W⁻¹‖₂) and one pair in time.

    Args:
        reset_map: Δ_{f,x}(t, x_f⁻) → x_f⁺.
        constants: Gives the norm's weight W.
        t: Time [s].
        x: Pre-impact output error (2m).
        dx: Step in the balanced coordinates z = W x [m/s, rad/s].
        dt: Step in time [s].

    Returns:
        (‖∂Δ/∂t‖ [1/s·(m/s)], ‖∂Δ/∂x‖ [-]), both in the W-norm.
    """
    W = constants.W
    w_inv = np.linalg.inv(W)
    x = np.asarray(x, dtype=float)
    cols = []
    for e in np.eye(x.size):
        d = dx * (w_inv @ e)
        cols.append(W @ (reset_map(t, x + d) - reset_map(t, x - d)) / (2 * dx))
    jac = np.column_stack(cols)
    l_t = np.linalg.norm(W @ (reset_map(t + dt, x) - reset_map(t - dt, x))) / (2 * dt)
    return float(l_t), float(np.linalg.norm(jac, 2))


@dataclass(frozen=True, slots=True)
class PostImpactAnalysis:
    """The post-impact Lyapunov sequence of a run and the reset-map constants (Eqs. 14–19).

    Attributes:
        steps: Step indices k.
        V_plus: V|ₖ⁺ at each post-impact instant.
        V_minus: V|ₖ⁻ at each pre-impact instant.
        L_dt: L_Δt of Eq. 16 per impact, ‖∂Δ/∂t‖ at (ζ_k, x_f|ₖ⁻) (NaN without a reset map).
        L_dx: L_Δx of Eq. 17 per impact, ‖∂Δ/∂x‖ at (ζ_k, x_f|ₖ⁻) (NaN without a reset map).
        decreasing: Whether V|ₖ⁺ strictly decreases along the run.
        rate: c₃/2 of the constants [1/s].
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
        lines.append(f"rate c3/2 = {self.rate:.4g} 1/s; post-impact V sequence {verdict}")
        return "\n".join(lines)


def post_impact_analysis(constants: LyapunovConstants, impacts: Sequence[ImpactRecord],
                         reset_map: ResetMap | None = None, dt: float = 1e-6,
                         dx: float = 1e-6) -> PostImpactAnalysis:
    """V at each post-impact instant and the reset map's Lipschitz constants.

    Args:
        constants: From :func:`lyapunov_constants` or :func:`certifying_constants`.
        impacts: The run's impacts in order.
        reset_map: Δ_{f,x}(t, x_f⁻) → x_f⁺ of Eq. 12, or None to skip the Lipschitz estimates.
        dt: Time step of the central difference for L_Δt [s].
        dx: Step of the central differences for L_Δx, in balanced coordinates.
    """
    n = len(impacts)
    V_plus = np.array([constants.V(i.x_plus) for i in impacts])
    V_minus = np.array([constants.V(i.x_minus) for i in impacts])
    L_dt = np.full(n, np.nan)
    L_dx = np.full(n, np.nan)
    if reset_map is not None:
        for j, imp in enumerate(impacts):
            L_dt[j], L_dx[j] = reset_lipschitz(reset_map, constants, imp.nominal_time,
                                               imp.x_minus, dx=dx, dt=dt)
    decreasing = bool(n >= 2 and np.all(np.diff(V_plus) < 0))
    return PostImpactAnalysis(steps=tuple(i.step for i in impacts), V_plus=V_plus,
                              V_minus=V_minus, L_dt=L_dt, L_dx=L_dx, decreasing=decreasing,
                              rate=constants.rate)
