"""Tests of the Lyapunov analysis of Section 5.3 (control/stability.py)."""

import numpy as np
import pytest
import scipy.linalg

from phasewalk.control.stability import (
    ImpactRecord,
    closed_loop_matrix,
    lyapunov_constants,
    post_impact_analysis,
)
from phasewalk.exceptions import PhasewalkError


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


def test_exponential_bound_holds_along_exact_flows():
    """‖x(t)‖ ≤ √(c2/c1) e^{-c3/(2c2) t} ‖x(0)‖ along e^{At} x0 from random x0."""
    rng = np.random.default_rng(3)
    kp = rng.uniform(50, 500, 9)
    kd = rng.uniform(5, 60, 9)
    c = lyapunov_constants(kp, kd)
    for _ in range(20):
        x0 = rng.standard_normal(18)
        for t in np.linspace(0.0, 1.0, 21):
            xt = scipy.linalg.expm(c.A * t) @ x0
            bound = c.overshoot * np.exp(-c.rate * t) * np.linalg.norm(x0)
            assert np.linalg.norm(xt) <= bound * (1 + 1e-9)
            v = c.V(xt)
            assert c.c1 * xt @ xt * (1 - 1e-12) <= v <= c.c2 * xt @ xt * (1 + 1e-12)


def test_not_hurwitz_is_a_clear_error():
    """Non-positive gains give a PhasewalkError that says the loop is not Hurwitz."""
    with pytest.raises(PhasewalkError, match="not Hurwitz"):
        lyapunov_constants(400.0, -1.0)
    with pytest.raises(PhasewalkError, match="kp"):
        lyapunov_constants(np.ones(3), 40.0)


def test_lipschitz_estimates_of_an_affine_reset_map():
    """For Δ(t, x) = Bx + ct, L_Δt = ‖c‖ and L_Δx lies within [‖B‖/4, ‖B‖]."""
    rng = np.random.default_rng(0)
    B = rng.standard_normal((18, 18))
    cvec = rng.standard_normal(18)
    const = lyapunov_constants(400.0, 40.0)

    def reset(t, x):
        return B @ x + cvec * t

    impacts = []
    x = rng.standard_normal(18)
    for k in range(1, 5):
        x_minus = x
        x_plus = 0.5 ** k * x_minus
        impacts.append(ImpactRecord(k, 0.4 * k, 0.4 * k, x_minus, x_plus))
    res = post_impact_analysis(const, impacts, reset, samples=32)
    norm_b = np.linalg.norm(B, 2)
    np.testing.assert_allclose(res.L_dt, np.linalg.norm(cvec), rtol=1e-8)
    assert np.all(res.L_dx <= norm_b * (1 + 1e-9)) and np.all(res.L_dx >= norm_b / 4)
    assert res.decreasing
    assert "decreases" in res.table()


def test_increasing_sequence_is_reported():
    """A growing post-impact error gives the verdict 'does not decrease'."""
    const = lyapunov_constants(400.0, 40.0)
    x = np.ones(18)
    impacts = [ImpactRecord(k, k, k, x, x * k) for k in range(1, 4)]
    res = post_impact_analysis(const, impacts)
    assert not res.decreasing and np.all(np.isnan(res.L_dx))
    assert "does not decrease" in res.table()


def test_step_contraction_is_eq19_with_signed_timing_error():
    """Eq. 19's factor uses T_k − ζ_k with its sign: an early touchdown makes it larger."""
    c = lyapunov_constants(400.0, 40.0)
    r, k = c.rate, c.overshoot
    late = c.step_contraction(zeta_k=1.0, t_prev=0.5, t_k=1.01, L_d=1.0)
    early = c.step_contraction(zeta_k=1.0, t_prev=0.5, t_k=0.99, L_d=1.0)
    assert late == pytest.approx(k * np.exp(-r * 0.5) * (1 + np.exp(-r * 0.01)), rel=1e-12)
    assert early == pytest.approx(k * np.exp(-r * 0.5) * (1 + np.exp(r * 0.01)), rel=1e-12)
    assert early > late
