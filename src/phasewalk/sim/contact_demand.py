r"""What the ``enforced`` sole cannot give of a predicted contact demand (issue 21).

The adoption check's predictions (:mod:`phasewalk.sim.prospects`) ask the stance contact for
the wrench that tracking the references needs. Where the sole cannot give it — a centre of
pressure beyond its edges (less the controller's ``cop_margin``), a force beyond the friction
cone, the foot pulling on the ground — the controller's QP cannot realize the outputs'
accelerations and their error grows instead. Measured here as the CoM velocity error the
missing wrench leaves (ankle moments beyond the sole about the CoM height, m h Δÿ = ΔM as for
an inverted pendulum about a clipped centre of pressure; missing forces over the mass), and,
integrated once more, as the position error it leaves at the landing, with which a pre-impact
pose is checked for reach again.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

__all__ = ["contact_ratio", "contact_shortfall", "lands_within_reach"]


def lands_within_reach(fn: Callable[..., Any], p: np.ndarray, dp: np.ndarray,
                       ddp: np.ndarray, ankle: np.ndarray, drift: float) -> bool:
    """Whether a pre-impact pose is still within the legs' reach with the hip moved ``drift``
    along each leg (away from the landing ankle, then away from the stance ankle: the worst
    direction for that leg's reach).

    Args:
        fn: A prediction sample map over one sample (``prospects.prediction_sample``'s), or
            a callable of the same arguments and result (e.g. its buffered evaluation,
            ``PredictionFunctions.evaluate``).
        p: The outputs of the pose (9: hip, trunk, landing ankle) [m, rad].
        dp: Their rates (9).
        ddp: Their accelerations (9).
        ankle: The stance ankle [m] (3).
        drift: How far the hip is moved [m].
    """
    hip, swing = p[0:3], p[6:9]
    for end in (swing, ankle):
        leg = hip - end
        moved = p.copy()
        moved[0:3] = hip + drift * leg / max(float(np.linalg.norm(leg)), 1e-9)
        out = np.asarray(fn(moved[:, None], dp[:, None], ddp[:, None], ankle))
        if not np.all(np.isfinite(out)):
            return False
    return True


def contact_shortfall(ts: np.ndarray, ankle: np.ndarray, f: np.ndarray,
                      sole: tuple[float, float], friction: float, mass: float,
                      height: np.ndarray) -> tuple[float, float]:
    """What the sole cannot give of a demanded contact wrench (module docstring): the CoM
    velocity error it leaves, ∫ (ΔM_x + ΔM_y) / (m h) + (ΔF_z + ΔF_xy) / m dt, and the
    position error, that integrated once more (trapezoids).

    Args:
        ts: Sample times [s] (n).
        ankle: The demanded ankle torque about x, y, z [N·m] (3×n).
        f: The demanded contact force [N] (3×n).
        sole: The centre of pressure's reach from the ankle, sagittal and lateral [m].
        friction: μ [-].
        mass: The robot's mass [kg].
        height: The CoM height above the ankle [m] (n).

    Returns:
        The velocity error [m/s] and the position error at the last sample [m].
    """
    if len(ts) < 2:
        return 0.0, 0.0
    fz = f[2]
    up = np.maximum(fz, 0.0)
    moment = (np.maximum(np.abs(ankle[0]) - sole[1] * up, 0.0)
              + np.maximum(np.abs(ankle[1]) - sole[0] * up, 0.0))
    force = np.maximum(-fz, 0.0) + np.maximum(np.hypot(f[0], f[1]) - friction * up, 0.0)
    rate = moment / (mass * np.maximum(height, 1e-3)) + force / mass
    vel = np.r_[0.0, np.cumsum(0.5 * (rate[1:] + rate[:-1]) * np.diff(ts))]
    return float(vel[-1]), float(np.sum(0.5 * (vel[1:] + vel[:-1]) * np.diff(ts)))


def contact_ratio(ankle: np.ndarray, f: np.ndarray, sole: tuple[float, float],
                  friction: float) -> float:
    """The largest demand on the stance contact relative to what the sole gives,
    max(|CoP_x| / reach_x, |CoP_y| / reach_y, ‖f_xy‖ / (μ f_z)), inf where f_z ≤ 0 [-].

    Args:
        ankle: The demanded ankle torque about x, y, z [N·m] (3×n).
        f: The demanded contact force [N] (3×n).
        sole: The centre of pressure's reach from the ankle, sagittal and lateral [m].
        friction: μ [-].
    """
    if f.shape[1] == 0:
        return 0.0
    fz = f[2]
    if np.any(fz <= 0.0):
        return float("inf")
    return float(np.max(np.maximum.reduce([np.abs(ankle[1]) / fz / sole[0],
                                           np.abs(ankle[0]) / fz / sole[1],
                                           np.hypot(f[0], f[1]) / (friction * fz)])))
