"""Tests of the Lyapunov analysis of Section 5.3 (control/stability.py, control/certificate.py).

References: closed-form 2x2 Lyapunov solutions, the exact flow e^{At} (scipy expm), and affine
reset maps whose Lipschitz constants are matrix norms.
"""

import numpy as np
import pytest
import scipy.linalg

from phasewalk.control.certificate import Verdict, stability_report
from phasewalk.control.stability import (
    ImpactRecord,
    balancing,
    certifying_constants,
    closed_loop_matrix,
    lyapunov_constants,
    post_impact_analysis,
    reset_lipschitz,
)
from phasewalk.exceptions import PhasewalkError

STEP = 0.458  # the flat walk's shortest step [s]


def _p_block(a: float, b: float) -> np.ndarray:
    """Closed-form P of AᵀP + PA = −I for A = [[0, 1], [−a, −b]]."""
    p2 = 1.0 / (2.0 * a)
    p3 = (p2 + 0.5) / b
    p1 = a * p3 + b * p2
    return np.array([[p1, p2], [p2, p3]])


def test_closed_loop_matrix_has_eq12_blocks():
    """A of Eq. 12 is [[0, I], [-K_P, -K_D]]."""
    A = closed_loop_matrix(400.0, 40.0)
    assert A.shape == (18, 18)
    np.testing.assert_array_equal(A[:9, 9:], np.eye(9))
    np.testing.assert_array_equal(A[9:, :9], -400.0 * np.eye(9))
    np.testing.assert_array_equal(A[9:, 9:], -40.0 * np.eye(9))


def test_lyapunov_P_matches_closed_form_for_paper_gains():
    """P from scipy equals the per-output 2x2 closed form for K_P = 400 I, K_D = 40 I."""
    c = lyapunov_constants(400.0, 40.0)
    blk = _p_block(400.0, 40.0)
    for i in range(9):
        idx = [i, 9 + i]
        np.testing.assert_allclose(c.P[np.ix_(idx, idx)], blk, rtol=1e-12, atol=1e-14)
    residual = c.A.T @ c.P + c.P @ c.A + np.eye(18)
    assert np.max(np.abs(residual)) < 1e-10
    eig = np.linalg.eigvalsh(blk)
    assert c.c1 == pytest.approx(eig[0], rel=1e-12)
    assert c.c2 == pytest.approx(eig[1], rel=1e-12)
    assert c.hurwitz and c.spectral_abscissa == pytest.approx(-20.0, rel=1e-6)
    # With Q = I, V̇ = −‖x‖² ≤ −V/c₂: the rate of ‖x‖ is 1/(2c₂), the 0.099 1/s.
    assert c.rate == pytest.approx(1 / (2 * eig[1]), rel=1e-9)
    assert c.rate == pytest.approx(0.0988, abs=1e-4)


def test_certifying_Q_solves_the_lyapunov_equation_with_rate_near_the_pole():
    """The chosen Q: AᵀP + PA = −Q, Q ≻ 0, and V̇ ≤ −c₃V with c₃/2 within 12 % of the pole."""
    c = certifying_constants(400.0, 40.0, STEP)
    assert np.max(np.abs(c.A.T @ c.P + c.P @ c.A + c.Q)) < 1e-9 * np.max(np.abs(c.Q))
    assert np.linalg.eigvalsh(c.Q)[0] > 0 and np.linalg.eigvalsh(c.P)[0] > 0
    # c₃ is the largest constant with Q ⪰ c₃ P: Q − c₃P is PSD and singular.
    gap = np.linalg.eigvalsh(c.Q - c.c3 * c.P)
    assert gap[0] > -1e-9 * c.c3 * np.max(np.abs(c.P)) and abs(gap[0]) < 1e-6 * np.max(gap)
    assert 0.88 * 20.0 < c.rate < 20.0  # measured 17.80 1/s against the −20 1/s pole
    assert c.rate > 150 * lyapunov_constants(400.0, 40.0).rate
    # Not loose: within 3x of the exact sup_t ‖W e^{At} W⁻¹‖ e^{rate t} (measured 2.7x; a
    # quadratic V cannot follow the Jordan block's transient exactly).
    w, w_inv = c.W, np.linalg.inv(c.W)
    exact = max(np.linalg.norm(w @ scipy.linalg.expm(c.A * t) @ w_inv, 2) * np.exp(c.rate * t)
                for t in np.linspace(0.0, 1.0, 401))
    assert exact <= c.overshoot < 3 * exact
    # The balanced norm: W = blockdiag(√K_P, I).
    np.testing.assert_allclose(np.diag(balancing(400.0)), np.r_[np.full(9, 20.0), np.ones(9)])


@pytest.mark.parametrize("choice", ["identity", "certifying"])
def test_exponential_bound_holds_along_exact_flows(choice):
    """‖x(t)‖ ≤ √(c2/c1) e^{-rate t} ‖x(0)‖ along e^{At} x0 (expm), for random gains."""
    rng = np.random.default_rng(3)
    kp = rng.uniform(50, 500, 9)
    kd = 2 * np.sqrt(kp) * rng.uniform(0.8, 1.5, 9)
    c = (lyapunov_constants(kp, kd) if choice == "identity"
         else certifying_constants(kp, kd, STEP))
    w, w_inv = c.W, np.linalg.inv(c.W)
    worst = 0.0
    for t in np.linspace(0.0, 1.0, 201):
        phi = w @ scipy.linalg.expm(c.A * t) @ w_inv
        worst = max(worst, np.linalg.norm(phi, 2) * np.exp(c.rate * t))
    assert worst <= c.overshoot * (1 + 1e-9)
    for _ in range(10):
        x0 = rng.standard_normal(18)
        xt = scipy.linalg.expm(c.A * 0.3) @ x0
        v = c.V(xt)
        assert c.c1 * c.norm(xt) ** 2 * (1 - 1e-9) <= v <= c.c2 * c.norm(xt) ** 2 * (1 + 1e-9)


def test_not_hurwitz_is_a_clear_error():
    """Non-positive gains give a PhasewalkError that says the loop is not Hurwitz."""
    with pytest.raises(PhasewalkError, match="not Hurwitz"):
        lyapunov_constants(400.0, -1.0)
    with pytest.raises(PhasewalkError, match="not Hurwitz"):
        certifying_constants(400.0, -1.0, STEP)
    with pytest.raises(PhasewalkError, match="kp"):
        lyapunov_constants(np.ones(3), 40.0)
    with pytest.raises(PhasewalkError, match="step_time"):
        certifying_constants(400.0, 40.0, 0.0)


def _affine(B: np.ndarray, cvec: np.ndarray, d: np.ndarray, zeta: float):
    def reset(t, x):
        return B @ x + cvec * (t - zeta) + d
    return reset


@pytest.mark.parametrize("choice", ["identity", "certifying"])
def test_lipschitz_constants_of_an_affine_reset_map(choice):
    """For Δ(t, x) = Bx + c t, L_Δt = ‖Wc‖ and L_Δx = ‖W B W⁻¹‖₂ (1e-6)."""
    rng = np.random.default_rng(0)
    B = rng.standard_normal((18, 18))
    cvec = rng.standard_normal(18)
    const = (lyapunov_constants(400.0, 40.0) if choice == "identity"
             else certifying_constants(400.0, 40.0, STEP))
    reset = _affine(B, cvec, np.zeros(18), 0.0)
    w = const.W
    l_t, l_x = reset_lipschitz(reset, const, 0.4, rng.standard_normal(18))
    assert l_t == pytest.approx(np.linalg.norm(w @ cvec), rel=1e-6)
    assert l_x == pytest.approx(np.linalg.norm(w @ B @ np.linalg.inv(w), 2), rel=1e-6)
    impacts = [ImpactRecord(k, 0.4 * k, 0.4 * k, x, 0.5**k * x)
               for k, x in enumerate(rng.standard_normal((4, 18)), start=1)]
    res = post_impact_analysis(const, impacts, reset)
    np.testing.assert_allclose(res.L_dx, np.linalg.norm(w @ B @ np.linalg.inv(w), 2),
                               rtol=1e-6)


def test_increasing_sequence_is_reported():
    """A growing post-impact error gives the verdict 'does not decrease'."""
    const = lyapunov_constants(400.0, 40.0)
    x = np.ones(18)
    impacts = [ImpactRecord(k, k, k, x, x * k) for k in range(1, 4)]
    res = post_impact_analysis(const, impacts)
    assert not res.decreasing and np.all(np.isnan(res.L_dx))
    assert "does not decrease" in res.table()


def test_eq19_factor_bounds_the_exact_hybrid_step():
    """Eq. 19's factor dominates the exact worst case ‖R e^{A(T_k − T_{k−1})}‖ of a linear
    reset x⁺ = R x⁻ (L_d = ‖R‖), early and late, and is larger for an early touchdown."""
    c = certifying_constants(400.0, 40.0, STEP)
    rng = np.random.default_rng(5)
    R = np.eye(18) + 0.3 * rng.standard_normal((18, 18))
    w, w_inv = c.W, np.linalg.inv(c.W)
    L_d = np.linalg.norm(w @ R @ w_inv, 2)
    ratios = {}
    for dt in (-0.02, 0.0, 0.02):
        for tau in (0.2, STEP, 0.6):
            exact = np.linalg.norm(w @ R @ scipy.linalg.expm(c.A * (tau + dt)) @ w_inv, 2)
            factor = c.step_contraction(zeta_k=tau, t_prev=0.0, t_k=tau + dt, L_d=L_d)
            assert exact <= factor
            ratios[dt, tau] = factor / exact
    assert max(ratios.values()) < 40  # measured 6.9-12.8: the bound is not vacuous
    early = c.step_contraction(zeta_k=1.0, t_prev=0.5, t_k=0.99, L_d=1.0)
    late = c.step_contraction(zeta_k=1.0, t_prev=0.5, t_k=1.01, L_d=1.0)
    assert early > late


def _linear_run(R: np.ndarray, cvec: np.ndarray, d: np.ndarray, durations, x0, speed):
    """Impacts of the exact hybrid system ẋ = Ax, x⁺ = Δ(T_k, x⁻) with affine Δ."""
    A = closed_loop_matrix(400.0, 40.0)
    t, x, impacts, maps = 0.0, np.asarray(x0, float), [], []
    for k, tau in enumerate(durations, start=1):
        zeta = t + tau
        # The guard to first order: the swing ankle lands when its height error cancels the
        # nominal height, descending at ``speed``.
        late = -(scipy.linalg.expm(A * tau) @ x)[8] / speed
        x_minus = scipy.linalg.expm(A * (tau + late)) @ x
        reset = _affine(R, cvec, d, zeta)
        x_plus = reset(zeta + late, x_minus)
        impacts.append(ImpactRecord(k, zeta + late, zeta, x_minus, x_plus))
        maps.append((zeta, reset))
        t, x = zeta + late, x_plus

    def reset_map(time, xm):
        return min(maps, key=lambda m: abs(m[0] - time))[1](time, xm)

    return impacts, reset_map


def test_certificate_verdicts_on_exact_linear_runs():
    """Exact hybrid runs: a contracting reset is certified with zero flow residual; a reset
    with an (A2) residual is 'bounded'; an expanding one is 'not certified' naming L_dx."""
    c = certifying_constants(400.0, 40.0, STEP)
    rng = np.random.default_rng(2)
    durations = [0.5, 0.46, 0.48]
    x0 = 0.01 * rng.standard_normal(18)
    R = np.eye(18) + 0.2 * rng.standard_normal((18, 18))
    cvec = 0.5 * rng.standard_normal(18)
    speeds = [-0.05] * 3
    impacts, reset = _linear_run(R, cvec, np.zeros(18), durations, x0, speeds[0])
    rep = stability_report(c, impacts, reset, (0.0, x0), speeds)
    assert rep.verdict is Verdict.CERTIFIED, rep.reason
    for s in rep.steps:
        assert s.flow_residual < 1e-12 and s.a2_residual < 1e-12 and s.holds
        assert s.L_dx == pytest.approx(np.linalg.norm(c.W @ R @ np.linalg.inv(c.W), 2),
                                       rel=1e-6)
        assert s.L_tx == pytest.approx(1 / (20.0 * 0.05), rel=1e-12)
    d = np.zeros(18)
    d[9] = 0.05  # 5 cm/s of hip velocity left by the reset at ζ_k: (A2) not met
    impacts, reset = _linear_run(R, cvec, d, durations, x0, speeds[0])
    rep = stability_report(c, impacts, reset, (0.0, x0), speeds)
    assert rep.verdict is Verdict.BOUNDED and "(A2) residual 0.05" in rep.reason
    assert rep.a2_residual_max == pytest.approx(0.05, rel=1e-9)
    big = 200.0 * np.eye(18)
    impacts, reset = _linear_run(big, cvec, np.zeros(18), durations, x0, speeds[0])
    rep = stability_report(c, impacts, reset, (0.0, x0), speeds)
    assert rep.verdict is Verdict.NOT_CERTIFIED
    worst = max(rep.steps, key=lambda s: s.contraction)
    assert f"step {worst.step}" in rep.reason and "L_dx = 200" in rep.reason
    assert f"{worst.contraction:.3g} times too large" in rep.reason
    with pytest.raises(PhasewalkError, match="guard_speeds"):
        stability_report(c, impacts, reset, (0.0, x0), speeds[:2])
