"""Tests of the invariant and recoverability bundles (planner/bundles.py).

Reference: scipy rollouts of the PIPM with torso torque and a disturbance torque,
ẍ = ω²(x − x_f) − ω²(τ_y + τ_d)/(m g); "worst disturbance" is |τ_d| = d_max opposing the
recovery torque.
"""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from phasewalk.planner.bundles import (
    lateral_bundles,
    lateral_recovery_torque,
    sagittal_bundles,
    sagittal_recovery_torque,
)

G = 9.81
MASS = 38.0
TAU_MAX = 20.0
D_MAX = 2.0
EPS = 0.02
ZETA_BAR = 0.1
UMAX = TAU_MAX / (MASS * G)
WMAX = D_MAX / (MASS * G)
OMEGA = np.sqrt(G / 0.62)
XF, XS, VA = 0.0, 0.15, 0.45


def _sigma(x, dx):
    return dx**2 - OMEGA**2 * (x - XF) ** 2 - VA**2


def _rollout_sagittal(x0, dx0, torque, x_end, disturbance=0.0, d_max=D_MAX):
    """Integrate ẍ = ω²(x − x_f) − ω²(τ_y + τ_d)/(m g) from x0 until x reaches x_end.

    ``disturbance`` is a constant τ_d [N·m] or "worst": d_max against the recovery, i.e.
    τ_d = −d_max sign(σ) (it pushes σ away from 0) [N·m].
    """

    def rhs(_t, s):
        tau = torque(s[0], s[1])
        d = (-d_max * np.sign(_sigma(s[0], s[1])) if disturbance == "worst" else disturbance)
        return [s[1], OMEGA**2 * (s[0] - XF) - OMEGA**2 * (tau + d) / (MASS * G)]

    def reach(_t, s):
        return s[0] - x_end

    reach.terminal = True
    stall = lambda _t, s: s[1] - 1e-6  # noqa: E731
    stall.terminal = True
    sol = solve_ivp(rhs, (0, 5.0), [x0, dx0], events=[reach, stall], rtol=1e-11, atol=1e-12,
                    max_step=1e-2, method="DOP853")
    return sol


def _bundle(x, dx, w_max=WMAX):
    out = sagittal_bundles()(x, dx, XF, OMEGA, VA, XS, EPS, UMAX, ZETA_BAR, w_max)
    return [float(o) for o in out]


def _law(x, dx):
    return float(sagittal_recovery_torque()(_sigma(x, dx), EPS, TAU_MAX))


def test_deviation_is_constant_on_torque_free_curves():
    """σ_x is constant along a torque-free PIPM flow (scipy integration)."""
    sol = _rollout_sagittal(-0.15, 0.7, lambda x, dx: 0.0, 0.15)
    s = _sigma(sol.y[0], sol.y[1])
    assert np.ptp(s) < 1e-9


def test_states_inside_R_reach_B_before_the_recovery_phase_ends():
    """Sampled states in R reach B(ε) within min(ζ̄, x_s − x) under the recovery law and the
    worst disturbance."""
    rng = np.random.default_rng(1)
    checked = 0
    for _ in range(60):
        x0 = rng.uniform(-0.15, 0.12)
        sigma, _, rho, _, _, _ = _bundle(x0, 0.6)
        target = rng.uniform(-rho, rho) * 0.999
        dx0 = np.sqrt(VA**2 + OMEGA**2 * (x0 - XF) ** 2 + target)
        _, _, _, in_r, _, _ = _bundle(x0, dx0)
        if not in_r:
            continue
        checked += 1
        x_end = x0 + min(ZETA_BAR, XS - x0)
        sol = _rollout_sagittal(x0, dx0, _law, x_end, disturbance="worst")
        assert sol.status == 1 and sol.t_events[0].size == 1, "phase stalled"
        assert abs(_sigma(sol.y[0, -1], sol.y[1, -1])) <= EPS * (1 + 1e-6)
    assert checked >= 40


def test_states_just_outside_R_cannot_reach_B_with_bang_bang():
    """Just outside R, even the bang-bang torque (the best admissible) ends outside B(ε) under
    the worst disturbance: R is the largest set the input can guarantee."""
    for x0 in np.linspace(-0.15, 0.12, 9):
        for sign in (1.0, -1.0):
            _, _, rho, _, _, _ = _bundle(x0, 0.6)
            sig0 = sign * rho * 1.02
            dx2 = VA**2 + OMEGA**2 * (x0 - XF) ** 2 + sig0
            if dx2 <= 0:
                continue
            dx0 = np.sqrt(dx2)
            assert not _bundle(x0, dx0)[3]
            x_end = x0 + min(ZETA_BAR, XS - x0)
            sol = _rollout_sagittal(x0, dx0, lambda x, dx, s=sign: s * TAU_MAX, x_end,
                                    disturbance="worst")
            if sol.t_events[0].size == 0:
                continue  # stalled before x_end: certainly not recovered
            assert abs(_sigma(sol.y[0, -1], sol.y[1, -1])) > EPS


def test_invariant_bundle_holds_under_worst_disturbance():
    """States in B(ε) stay there under the recovery law against ±d_max disturbance torque
    (constant, or always pushing σ away from 0) and settle at |σ| = ε d_max/τ_max."""
    d_max = 2.0
    for sig0 in np.linspace(-EPS, EPS, 7):
        for d in (d_max, -d_max, "worst"):
            x0 = -0.15
            dx0 = np.sqrt(VA**2 + OMEGA**2 * (x0 - XF) ** 2 + sig0)
            sol = _rollout_sagittal(x0, dx0, _law, XS, disturbance=d)
            s = _sigma(sol.y[0], sol.y[1])
            assert np.max(np.abs(s)) <= EPS * (1 + 1e-6)
            # the proportional law settles where it balances the disturbance: ε d_max/τ_max
            assert abs(s[-1]) == pytest.approx(EPS * d_max / TAU_MAX, rel=1e-3)


def test_rho_shrinks_to_epsilon_at_the_switch():
    """ρ(x) = ε + 2ω²(ū − w̄) min(ζ̄, x_s − x) and equals ε at and past x_s."""
    rho_mid = _bundle(0.0, 0.5)[2]
    assert rho_mid == pytest.approx(EPS + 2 * OMEGA**2 * (UMAX - WMAX) * ZETA_BAR, rel=1e-12)
    assert _bundle(XS, 0.6)[2] == pytest.approx(EPS, rel=1e-12)


def test_disturbance_shrinks_R_as_the_worst_case_rollout_says():
    """States in R without disturbance but outside R(d_max) do not reach B(ε) under the worst
    disturbance, though they do without it: disturbance_max shrinks R by exactly ū − w̄."""
    d_big = 8.0  # N·m: R's width over ζ̄ shrinks by 40 %
    w_big = d_big / (MASS * G)
    checked = 0
    for x0 in np.linspace(-0.15, 0.0, 4):
        rho_0, rho_d = _bundle(x0, 0.6, 0.0)[2], _bundle(x0, 0.6, w_big)[2]
        assert rho_d - EPS == pytest.approx((rho_0 - EPS) * (1 - w_big / UMAX), rel=1e-12)
        sig0 = 0.5 * (rho_0 + rho_d)  # too fast: between the two widths
        dx0 = np.sqrt(VA**2 + OMEGA**2 * (x0 - XF) ** 2 + sig0)
        assert _bundle(x0, dx0, 0.0)[3] == 1.0 and _bundle(x0, dx0, w_big)[3] == 0.0
        x_end = x0 + min(ZETA_BAR, XS - x0)
        free = _rollout_sagittal(x0, dx0, _law, x_end)
        assert abs(_sigma(*free.y[:, -1])) <= EPS * (1 + 1e-6)
        hit = _rollout_sagittal(x0, dx0, _law, x_end, disturbance="worst", d_max=d_big)
        assert hit.t_events[0].size == 1 and abs(_sigma(*hit.y[:, -1])) > EPS
        checked += 1
    assert checked == 4


def test_invariance_needs_authority_left_after_the_disturbance():
    """inward_rate = 2ω²(ū − w̄) is dσ/dx at B's boundary under the worst disturbance
    (rollout); with d ≥ τ_max it is ≤ 0, nothing is in B(ε), and a rollout leaves B."""
    x0 = -0.1
    dx0 = np.sqrt(VA**2 + OMEGA**2 * (x0 - XF) ** 2 + EPS)
    rate = _bundle(x0, dx0)[5]
    assert rate == pytest.approx(2 * OMEGA**2 * (UMAX - WMAX), rel=1e-12)
    assert _law(x0, dx0) == pytest.approx(TAU_MAX, rel=1e-9)  # the law's torque at σ = ε
    sol = _rollout_sagittal(x0, dx0, lambda x, dx: TAU_MAX, x0 + 0.05, disturbance=-D_MAX)
    slope = (_sigma(*sol.y[:, -1]) - EPS) / (sol.y[0, -1] - x0)
    assert slope == pytest.approx(-rate, rel=1e-6)
    w_over = 1.05 * UMAX
    assert _bundle(x0, dx0, w_over)[1] == 0.0 and _bundle(x0, dx0, w_over)[5] < 0
    out = _rollout_sagittal(x0, dx0, _law, XS, disturbance=-1.05 * TAU_MAX)
    assert np.max(_sigma(out.y[0], out.y[1])) > EPS


def _rollout_lateral(y0, dy0, yf, e_nom, T, torque):
    """Lateral PIPM with the torque and the worst disturbance, d_max against the torque."""

    def rhs(_t, s):
        tau = torque(s)
        return [s[1], OMEGA**2 * (s[0] - yf) + OMEGA**2 * (tau - D_MAX * np.sign(tau))
                / (MASS * G)]

    return solve_ivp(rhs, (0, T), [y0, dy0], rtol=1e-11, atol=1e-12, max_step=1e-2,
                     method="DOP853")


def test_lateral_recovery_reaches_B_for_states_in_R_and_not_outside():
    """Lateral states classified in R reach B_y under the lateral law against the worst
    disturbance; others do not."""
    yf = 0.1
    y0, dy0 = 0.0, 0.25
    e_nom = dy0**2 - OMEGA**2 * (y0 - yf) ** 2
    T = 0.35
    fun = lateral_bundles()
    law = lateral_recovery_torque()
    inside = outside = 0
    for dsig in np.linspace(-0.055, 0.1, 17):
        dy = np.sqrt(dy0**2 + dsig)
        _, _, _, in_r = (float(v) for v in fun(y0, dy, yf, OMEGA, e_nom, T, EPS, UMAX, WMAX))

        def tau(s):
            sig = s[1] ** 2 - OMEGA**2 * (s[0] - yf) ** 2 - e_nom
            return float(law(sig, s[1], EPS, TAU_MAX))

        sol = _rollout_lateral(y0, dy, yf, e_nom, T, tau)
        sig_end = sol.y[1, -1] ** 2 - OMEGA**2 * (sol.y[0, -1] - yf) ** 2 - e_nom
        if in_r:
            inside += 1
            assert abs(sig_end) <= EPS * (1 + 1e-4)
        else:
            outside += 1
            assert abs(sig_end) > EPS * (1 - 1e-4)
    assert inside and outside


def test_min_speed_is_the_slowest_point_of_the_worst_case_recovery():
    """For slow states (σ < 0) in R, ``min_speed2`` is the smallest ẋ² a rollout under full
    torque against the worst disturbance passes through (1e-6) when it is still outside B(ε)
    at x' = x_f − (ū − w̄), where the disturbed recovery is slowest; otherwise a lower bound
    of the whole recovery under the law."""
    for x0 in (-0.1, -0.08, -0.06, -0.15):
        rho = _bundle(x0, 0.6)[2]
        sig0 = -0.9 * rho
        dx0 = np.sqrt(VA**2 + OMEGA**2 * (x0 - XF) ** 2 + sig0)
        out = _bundle(x0, dx0)
        assert out[3] == 1.0
        x_slow = XF - (UMAX - WMAX)
        if sig0 + 2 * OMEGA**2 * (UMAX - WMAX) * (x_slow - x0) < -EPS:
            sol = solve_ivp(lambda _t, s: [s[1], OMEGA**2 * (s[0] - XF) + OMEGA**2
                                           * (TAU_MAX - D_MAX) / (MASS * G)],
                            (0, 2.0), [x0, dx0], rtol=1e-12, atol=1e-12, dense_output=True,
                            events=lambda _t, s, xe=x_slow + 0.02: s[0] - xe, method="DOP853")
            ts = np.linspace(0.0, sol.t_events[0][0], 4001)
            speeds = sol.sol(ts)[1] ** 2
            assert out[4] == pytest.approx(speeds.min(), abs=1e-6)
            assert sol.sol(ts[np.argmin(speeds)])[0] == pytest.approx(x_slow, abs=1e-3)
        else:  # reaches B(ε) first: the law then keeps σ ≥ −ε, so ẋ² stays above the bound
            sol = _rollout_sagittal(x0, dx0, _law, XS, disturbance="worst")
            assert out[4] <= np.min(sol.y[1] ** 2) and out[4] > 0
