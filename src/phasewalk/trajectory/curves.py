r"""The swing-ankle and trunk Bézier curves of one step (conditions (A3), (A4), (iii)-(v)).

Step k runs from ζ_{k−1} to ζ_k (duration T = ζ_k − ζ_{k−1}); its phase is s = (t − ζ_{k−1})/T.

Swing ankle p_Sw,k: degree 6, control points P_0..P_6 (columns of a 3×7 matrix):

* P_0 = the lift-off ankle (the previous stance foot), P_1 = P_0 + v_0 T/6, so the curve starts
  with the previous step's post-impact swing velocity ṽ_Sw,k−1 (constraint (iii));
* P_6 = p_foot,k+1 (constraint (iv)), P_5 = P_6 − v_td T/6 with v_td the pre-impact touchdown
  velocity that Algorithm 2 chooses (ż_td < 0 so that the guard fires);
* P_2, P_3, P_4: horizontally at the fractions a = (a_2, a_3, a_4) of the way from P_1 to P_5
  (``SWING_ADVANCE`` = (1/4, 1/2, 3/4), evenly spaced, unless the step's swing needs another
  shape: a = (0, 1/2, 1) lifts the foot before it advances and lowers it after it has arrived,
  for a toe that must clear a riser just after lift-off or a heel a drop's edge just before
  touchdown, see :mod:`phasewalk.trajectory.nominal`); their heights are free (the NLP places
  them) so that the middle part s ∈ [s_a, 1 − s_a] (``CLEARANCE_WINDOW``) clears
  the highest terrain the swing passes over by ``clearance``. The bound is applied to the
  control points of the restricted curve (convex hull), so it holds on the whole middle part.
  The window [s_a, s_b] is an NLP parameter (:func:`clearance_matrix_symbolic`): a swing
  re-generated mid-step (re-planning) clears the terrain only over the part of its remaining
  curve that lies in the middle of the step's swing (see :mod:`phasewalk.trajectory.clearance`).

Trunk p_Tr,k (roll, pitch, yaw): degree 5 on [ζ_{k−1}, t_p], t_p = ζ_{k−1} + λ T (condition (v)),
with P_0 = 0 (upright at the switch, from the previous step), P_1 = P_0 + ω_0 λT/5 (the previous
post-impact trunk rate, constraint (iii)) and P_2 = ... = P_5 = 0, so p_Tr, ṗ_Tr and p̈_Tr
vanish at t_p and the trunk stays exactly upright afterwards (C² join with 0).
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from phasewalk.trajectory.bezier_polynomials import bernstein, subdivision_matrix

__all__ = [
    "CLEARANCE_WINDOW",
    "SWING_ADVANCE",
    "SWING_DEGREE",
    "TRUNK_DEGREE",
    "clearance_matrix",
    "clearance_matrix_symbolic",
    "naive_heights",
    "smoothness_matrix",
    "swing_control_points",
    "trunk_control_points",
]

SWING_DEGREE = 6
SWING_ADVANCE = (0.25, 0.5, 0.75)
"""Default horizontal fractions of P_2, P_3, P_4 between P_1 and P_5 (evenly spaced) [-]."""
TRUNK_DEGREE = 5
CLEARANCE_WINDOW = (0.25, 0.75)
"""The middle part of the swing, in phase s, where the ankle must clear the terrain."""


def swing_control_points(lift_off: Any, lift_off_velocity: Any, landing: Any,
                         touchdown_velocity: Any, heights: Any, duration: Any,
                         advance: Any = SWING_ADVANCE) -> Any:
    """The 3×7 control points of p_Sw,k (see the module docstring).

    Args:
        lift_off: Lift-off ankle position P_0 [m] (3).
        lift_off_velocity: Swing velocity at ζ_{k−1}, ṽ_Sw,k−1 [m/s] (3).
        landing: Touchdown ankle position p_foot,k+1 [m] (3).
        touchdown_velocity: Pre-impact swing velocity at ζ_k [m/s] (3).
        heights: Heights of P_2, P_3, P_4 [m] (3).
        duration: T = ζ_k − ζ_{k−1} [s].
        advance: Horizontal fractions a of P_2, P_3, P_4 between P_1 and P_5 [-] (3).

    Returns:
        A casadi matrix (DM for numeric inputs, else SX/MX) [m].
    """
    n = SWING_DEGREE
    p0 = ca.vertcat(*[lift_off[i] for i in range(3)])
    p6 = ca.vertcat(*[landing[i] for i in range(3)])
    p1 = p0 + ca.vertcat(*[lift_off_velocity[i] for i in range(3)]) * duration / n
    p5 = p6 - ca.vertcat(*[touchdown_velocity[i] for i in range(3)]) * duration / n
    inner = []
    for j in range(1, 4):
        xy = p1[:2] + advance[j - 1] * (p5[:2] - p1[:2])
        inner.append(ca.vertcat(xy, heights[j - 1]))
    return ca.horzcat(p0, p1, *inner, p5, p6)


def trunk_control_points(start_angle: Any, start_rate: Any, upright_duration: Any) -> Any:
    """The 3×6 control points of p_Tr,k on [ζ_{k−1}, t_p] [rad].

    Args:
        start_angle: Trunk (roll, pitch, yaw) at ζ_{k−1}: 0 after a touchdown (the previous
            step ends upright), the current angles when re-planning mid-step [rad] (3).
        start_rate: Trunk rates at ζ_{k−1}, ṽ_Tr,k−1 [rad/s] (3).
        upright_duration: t_p − ζ_{k−1} = λ T [s].
    """
    p0 = ca.vertcat(*[start_angle[i] for i in range(3)])
    p1 = p0 + ca.vertcat(*[start_rate[i] for i in range(3)]) * upright_duration / TRUNK_DEGREE
    zero = ca.DM.zeros(3)
    return ca.horzcat(p0, p1, zero, zero, zero, zero)


def clearance_matrix() -> np.ndarray:
    """S with S Pz the heights of the control points of p_Sw,z restricted to the middle part."""
    return subdivision_matrix(SWING_DEGREE, *CLEARANCE_WINDOW)


def clearance_matrix_symbolic(s_a: Any, s_b: Any) -> Any:
    """S(s_a, s_b) of :func:`clearance_matrix` for a window given as casadi expressions.

    Args:
        s_a: Start of the window in phase [-] (0 ≤ s_a ≤ s_b ≤ 1).
        s_b: End of the window in phase [-].

    Returns:
        The 7×7 casadi matrix with S Pz the restricted control-point heights.
    """
    n = SWING_DEGREE
    u = np.linspace(0.0, 1.0, n + 1)
    on_u_inv = ca.DM(np.linalg.inv(np.array([bernstein(n, float(x)) for x in u])))
    on_s = ca.vertcat(*[ca.horzcat(*bernstein(n, s_a + float(x) * (s_b - s_a))) for x in u])
    return on_u_inv @ on_s


def smoothness_matrix() -> np.ndarray:
    """Second differences of the 7 swing heights (5×7), for the shape regularization."""
    n = SWING_DEGREE + 1
    d = np.zeros((n - 2, n))
    for i in range(n - 2):
        d[i, i:i + 3] = (1.0, -2.0, 1.0)
    return d


def naive_heights(lift_off_z: float, lift_off_vz: float, landing_z: float, touchdown_vz: float,
                  duration: float, clear_height: float) -> np.ndarray:
    """Heights of P_2..P_4 that clear ``clear_height`` on the middle part (closed form).

    All three are set to one height H, the smallest for which every restricted control point is
    at least ``clear_height`` (each is affine in H with a positive slope).
    """
    n, s = SWING_DEGREE, clearance_matrix()
    fixed = np.array([lift_off_z, lift_off_z + lift_off_vz * duration / n, 0.0, 0.0, 0.0,
                      landing_z - touchdown_vz * duration / n, landing_z])
    slope = s[:, 2:5].sum(axis=1)
    return np.full(3, float(np.max((clear_height - s @ fixed) / slope)))
