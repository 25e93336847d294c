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
