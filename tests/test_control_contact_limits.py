"""Contact limits of the flat stance foot: CoP signs, margins and the QP rows."""

from __future__ import annotations

import numpy as np

from phasewalk.control import ContactLimits, contact_margins, contact_rows
from phasewalk.control.contact_limits import contact_upper
from phasewalk.model.layout import BIPED_FOOT

LIMITS = ContactLimits.from_foot(BIPED_FOOT)


def _wrench(cop: np.ndarray, force: np.ndarray, yaw: float = 0.0) -> np.ndarray:
    """τ about the ankle of a force applied at cop = (d_x, d_y, 0) plus a free yaw moment."""
    return np.cross(np.array([cop[0], cop[1], 0.0]), force) + np.array([0.0, 0.0, yaw])


def test_cop_from_ankle_torque_signs() -> None:
    """A force at a known CoP yields that CoP back: CoP_x = −τ_y/f_z, CoP_y = τ_x/f_z (1e-12)."""
    rng = np.random.default_rng(0)
    for _ in range(20):
        cop = rng.uniform(-0.05, 0.05, 2)
        force = np.array([rng.uniform(-50, 50), rng.uniform(-50, 50), rng.uniform(100, 500)])
        tau = _wrench(cop, force)
        assert abs(-tau[1] / force[2] - cop[0]) < 1e-12
        assert abs(tau[0] / force[2] - cop[1]) < 1e-12
        m = contact_margins(LIMITS, tau, force)
        assert abs(m[2] - (LIMITS.half_length - abs(cop[0]))) < 1e-12
        assert abs(m[3] - (LIMITS.half_width - abs(cop[1]))) < 1e-12


def test_rows_hold_iff_inside_polygon() -> None:
    """The linear rows accept a CoP inside the sole and reject one 1 cm outside."""
    matrix, _, groups = contact_rows(LIMITS)
    upper = contact_upper(groups)
    force = np.array([0.0, 0.0, 300.0])
    inside = np.concatenate([_wrench(np.array([0.09, -0.04]), force), force])
    outside = np.concatenate([_wrench(np.array([0.11, 0.0]), force), force])
    assert np.all(matrix @ inside <= upper + 1e-12)
    assert np.any(matrix @ outside > 1e-9)


def test_margins_flag_slip_and_lift() -> None:
    """Margins are negative outside the friction cone and for a pulling (negative) f_z."""
    slip = contact_margins(LIMITS, np.zeros(3), np.array([300.0, 0.0, 300.0]))
    lift = contact_margins(LIMITS, np.zeros(3), np.array([0.0, 0.0, -10.0]))
    assert slip[0] < 0 and slip[1] > 0
    assert lift[1] < 0 and lift[2] < 0 and lift[3] < 0


def _corner_lp(force: np.ndarray, tau_xy: np.ndarray, sign: float) -> float | None:
    """Extreme yaw moment of four corner forces in their pyramids with the given (f, τ_x, τ_y)."""
    from scipy.optimize import linprog

    mu, lx, ly = LIMITS.pyramid, LIMITS.half_length, LIMITS.half_width
    corners = [(sx * lx, sy * ly) for sx in (1, -1) for sy in (1, -1)]
    a_eq = np.zeros((5, 12))
    for i, (cx, cy) in enumerate(corners):
        j = 3 * i
        a_eq[0:3, j:j + 3] = np.eye(3)
        a_eq[3, j + 2], a_eq[4, j + 2] = cy, -cx  # τ_x = y f_z, τ_y = −x f_z (z = 0)
    c = np.zeros(12)
    for i, (cx, cy) in enumerate(corners):
        c[3 * i], c[3 * i + 1] = -cy, cx  # τ_z = x f_y − y f_x
    a_ub, b_ub = [], []
    for i in range(4):
        for k in (0, 1):
            for s in (1.0, -1.0):
                row = np.zeros(12)
                row[3 * i + k], row[3 * i + 2] = s, -mu
                a_ub.append(row)
                b_ub.append(0.0)
    res = linprog(-sign * c, A_ub=np.array(a_ub), b_ub=b_ub, A_eq=a_eq,
                  b_eq=np.r_[force, tau_xy], bounds=[(None, None)] * 12, method="highs")
    return None if res.status != 0 else float(c @ res.x)


def test_yaw_bounds_equal_corner_force_linear_program() -> None:
    """The wrench-cone yaw bounds equal the extreme yaw of admissible corner forces (1e-6)."""
    rng = np.random.default_rng(4)
    checked = 0
    for _ in range(60):
        fz = rng.uniform(100, 500)
        force = np.array([*rng.uniform(-0.3, 0.3, 2) * fz, fz])
        cop = rng.uniform(-0.8, 0.8, 2) * [LIMITS.half_length, LIMITS.half_width]
        tau = _wrench(cop, force)
        hi, lo = _corner_lp(force, tau[:2], 1.0), _corner_lp(force, tau[:2], -1.0)
        b_lo, b_hi = LIMITS.yaw_bounds(tau, force)
        if hi is None:
            assert b_lo > b_hi - 1e-9  # infeasible wrench: the cone is empty there too
            continue
        checked += 1
        assert abs(hi - b_hi) < 1e-6 and abs(lo - b_lo) < 1e-6
    assert checked >= 20


def test_yaw_rows_match_yaw_bounds() -> None:
    """The linear yaw rows accept τ_z inside [τ_min, τ_max] and reject it 0.1 N·m outside."""
    matrix, _, groups = contact_rows(LIMITS)
    yaw = [i for i, g in enumerate(groups) if g.value == "yaw"]
    force = np.array([20.0, -15.0, 300.0])
    tau = _wrench(np.array([0.02, -0.01]), force)
    lo, hi = LIMITS.yaw_bounds(tau, force)
    for tz, ok in ((lo + 0.1, True), (hi - 0.1, True), (lo - 0.1, False), (hi + 0.1, False)):
        z = np.r_[tau[:2], tz, force]
        assert bool(np.all(matrix[yaw] @ z <= 1e-12)) is ok
