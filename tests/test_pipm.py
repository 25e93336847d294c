"""Tests of the closed-form PIPM (planner/pipm.py) against Eq. 2 integrated numerically."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from phasewalk.exceptions import PhasewalkError
from phasewalk.planner import pipm

G = 9.81
M = 38.0


def _eq2_rhs(surface: np.ndarray, foot: np.ndarray, tau: np.ndarray):
    """Right-hand side of Eq. 2 on the surface: r × m(p̈ + g e_z) + τ = 0 projected on the
    surface's tangent vectors (1, 0, a), (0, 1, b), solved numerically for (ẍ, ÿ)."""
    a, b, c = surface
    tangents = np.array([[1.0, 0.0, a], [0.0, 1.0, b]])

    def residual(p: np.ndarray, u: np.ndarray) -> np.ndarray:
        acc = np.array([u[0], u[1], a * u[0] + b * u[1] + G])
        return np.cross(p - foot, M * acc) + tau

    def rhs(_t: float, s: np.ndarray) -> np.ndarray:
        p = np.array([s[0], s[1], a * s[0] + b * s[1] + c])
        r0 = residual(p, np.zeros(2))
        jac = np.column_stack([residual(p, e) - r0 for e in np.eye(2)])
        u = np.linalg.solve(tangents @ jac, -tangents @ r0)
        return np.array([s[2], s[3], u[0], u[1]])

    return rhs


def _random_step(rng: np.random.Generator):
    surface = np.array([rng.uniform(-0.3, 0.3), rng.uniform(-0.1, 0.1), rng.uniform(0.5, 0.8)])
    foot = np.array([rng.uniform(-0.2, 0.2), rng.uniform(-0.15, 0.15), rng.uniform(-0.1, 0.1)])
    tau = rng.uniform(-5.0, 5.0, 3)
    x0 = np.array([foot[0] - rng.uniform(0.05, 0.2), foot[1] + rng.uniform(-0.1, 0.1), 0.0,
                   rng.uniform(0.3, 0.8), rng.uniform(-0.3, 0.3), 0.0])
    w = pipm.omega_from_surface(surface, foot, G)
    return surface, foot, tau, x0, w


def test_flow_matches_eq2_integration() -> None:
    """Closed-form flow equals DOP853 integration of Eq. 2 on the surface to 1e-8 over whole steps."""
    rng = np.random.default_rng(0)
    flow = pipm.pipm_flow(M, G)
    worst = 0.0
    for _ in range(20):
        surface, foot, tau, x0, w = _random_step(rng)
        ts = np.linspace(0.0, 0.6, 13)
        sol = solve_ivp(_eq2_rhs(surface, foot, tau), (0.0, 0.6), x0[[0, 1, 3, 4]],
                        method="DOP853", rtol=1e-13, atol=1e-13, t_eval=ts)
        for j, t in enumerate(ts):
            p, v, _ = flow(ca.DM(x0), t, w, ca.DM(foot), ca.DM(surface), ca.DM(tau))
            p, v = np.asarray(p).ravel(), np.asarray(v).ravel()
            ref = sol.y[:, j]
            err = max(abs(p[0] - ref[0]), abs(p[1] - ref[1]), abs(v[0] - ref[2]),
                      abs(v[1] - ref[3]))
            worst = max(worst, err)
            assert p[2] == pytest.approx(surface @ [p[0], p[1], 1.0], abs=1e-12)
    assert worst < 1e-8


def test_flow_acceleration_satisfies_eq2_tangentially() -> None:
    """The flow's acceleration zeroes Eq. 2's tangential components, and all of it without torques."""
    rng = np.random.default_rng(1)
    flow = pipm.pipm_flow(M, G)
    for _ in range(20):
        surface, foot, tau, x0, w = _random_step(rng)
        for torques in (tau, np.zeros(3)):
            p, _, acc = (np.asarray(o).ravel() for o in
                         flow(ca.DM(x0), 0.3, w, ca.DM(foot), ca.DM(surface), ca.DM(torques)))
            res = np.cross(p - foot, M * (acc + [0.0, 0.0, G])) + torques
            a, b = surface[0], surface[1]
            assert abs(res @ [1.0, 0.0, a]) < 1e-9 and abs(res @ [0.0, 1.0, b]) < 1e-9
            if not torques.any():
                assert np.max(np.abs(res)) < 1e-9


def test_lateral_torque_sign_follows_eq2() -> None:
    """A positive τ_x accelerates the CoM towards +y (Eq. 2), unlike the sign printed in Eq. 4."""
    flow = pipm.pipm_flow(M, G)
    x0 = ca.DM([0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    _, _, acc = flow(x0, 0.0, 4.0, ca.DM([0.0, 0.0, 0.0]), ca.DM([0.0, 0.0, G / 16.0]),
                     ca.DM([10.0, 0.0, 0.0]))
    assert float(acc[1]) == pytest.approx(16.0 / (M * G) * 10.0, rel=1e-12)


def test_orbital_energy_conserved() -> None:
    """The orbital energy is constant along the torque-free flow (1e-12)."""
    rng = np.random.default_rng(2)
    flow, energy = pipm.pipm_flow(M, G), pipm.orbital_energy()
    for _ in range(10):
        surface, foot, _, x0, w = _random_step(rng)
        e0 = float(energy(x0[0], x0[3], w, foot[0]))
        for t in np.linspace(0.0, 0.7, 8):
            p, v, _ = flow(ca.DM(x0), t, w, ca.DM(foot), ca.DM(surface), ca.DM.zeros(3))
            assert float(energy(p[0], v[0], w, foot[0])) == pytest.approx(e0, abs=1e-12)
            ey0 = float(energy(x0[1], x0[4], w, foot[1]))
            assert float(energy(p[1], v[1], w, foot[1])) == pytest.approx(ey0, abs=1e-12)


def test_phase_curve_and_travel_time_match_flow() -> None:
    """The flow stays on its phase curve and the travel time reproduces the elapsed time (1e-10)."""
    rng = np.random.default_rng(3)
    flow, curve, travel = pipm.pipm_flow(M, G), pipm.phase_curve(), pipm.travel_time()
    for _ in range(10):
        surface, foot, _, x0, w = _random_step(rng)
        apex = float(np.sqrt(x0[3] ** 2 - w**2 * (x0[0] - foot[0]) ** 2 + 0j).real)
        if apex <= 0.0:
            continue
        t = rng.uniform(0.1, 0.6)
        p, v, _ = flow(ca.DM(x0), t, w, ca.DM(foot), ca.DM(surface), ca.DM.zeros(3))
        assert float(curve(p[0], w, foot[0], apex)) == pytest.approx(float(v[0]), abs=1e-10)
        assert float(travel(x0[0], x0[3], p[0], w, foot[0])) == pytest.approx(t, abs=1e-10)


def test_omega_eq5() -> None:
    """ω = sqrt(g / z_apex) with z_apex = a x_f + b y_f + c − z_f (Eq. 5)."""
    w = pipm.omega_from_surface((0.1, 0.2, 0.7), (0.3, -0.1, 0.05), G)
    assert w == pytest.approx(np.sqrt(G / (0.03 - 0.02 + 0.7 - 0.05)), rel=1e-14)


def test_surface_below_foot_raises() -> None:
    """A surface that is not above its foot (z_apex ≤ 0) is a PlanningError naming the step."""
    with pytest.raises(PhasewalkError, match=r"step 3: .*not above the foot"):
        pipm.omega_from_surface((0.0, 0.0, 0.1), (0.0, 0.0, 0.2), G, step=3)
