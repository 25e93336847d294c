r"""Algorithm 2 as one smooth, callback-free CasADi NLP per stance.

For step k (stance s, landing foot s.other at ζ_k) the decision variables are the pre-impact
swing-ankle velocity v_td = ṗ_Sw,k(ζ_k⁻) (3) and the heights of the free swing control points
(3, see :mod:`phasewalk.trajectory.curves`). With p_k(ζ_k) = (p_CoM,k(ζ_k⁻) − δ, 0,
p_foot,k+1) and ṗ_k(ζ_k) = (ṗ_CoM,k(ζ_k⁻), 0, v_td) (the hip at the planned CoM less the
robot's CoM offset δ, see :mod:`phasewalk.trajectory.nominal`; the trunk is upright and still
after t_p):

    θ⁻, θ̇⁻ = r⁻¹(p_k(ζ_k), ṗ_k(ζ_k))                (analytic IK of ``model``)
    θ̇⁺, Λ  = Δ_f(θ⁻, θ̇⁻)                              (Eq. 11, landing foot s.other)
    (ṽ_H, ṽ_Tr, ṽ_Sw) = J_r^{s.other}(θ⁻) θ̇⁺            (constraint (i), new stance's outputs)

    min  ‖ṽ_H − ṗ_CoM,k+1(ζ_k)‖² + ε ‖D P_z‖²
    s.t. |ṽ_Sw| ≤ max_swing_velocity, −ϵ ≤ ṽ_Sw,z,  |ṽ_Tr| ≤ max_trunk_rate    (ii)
         v_td,z ≤ −min_touchdown_speed                 (guard: the ankle lands moving down)
         v_td,x² + v_td,y² ≤ σ² v_td,z²                  (landing slope, σ = max_touchdown_slope)
         S(s_a, s_b) P_z ≥ max terrain + clearance     (clearance on the window [s_a, s_b])
         d_min² ≤ ‖p_Sw(s_j) − hip joint(s_j)‖² ≤ d_max²  (swing leg reach at ``REACH_PHASES``)
         z_Sw(s_j) ≥ h_j                                  (sole clearance at ``SOLE_PHASES``)
         v_td,z ≥ −max_touchdown_speed                   (a soft landing a real foot takes)

Sole clearance. The sole is level with its bottom face at the ankle point, so its box clears
the ground if the ankle is above the highest terrain under [x − R, x + R], R = L/2 + 5 mm (L the
sole length, ``SOLE_REACH_MARGIN``), by the margin c w(s) (c = ``sole_clearance``, w ramping
from 0 at lift-off and touchdown to 1 over the first and last ``SOLE_RAMP`` of the swing). The
NLP takes those required heights h_j at the 24 phases ``SOLE_PHASES`` (every 0.04) as the
parameter ``sole_heights``, so its rows z_Sw(s_j) ≥ h_j are linear; the caller
(:mod:`phasewalk.trajectory.nominal`) computes h_j from the exact step ground at the swing's
x(s_j), which depends on v_td,x only, and re-solves until the h_j of the solution's own x are
the ones it was solved with. Each sample's R also grows by the ankle's travel to its
neighbouring samples, which covers the ground between samples (measured: 19 fixed-R phases
let a heel clip a 0.1 m drop's edge by 10 mm between samples; 49 phases made the rows so
nearly dependent that the generated SQP stalled; a fixed 30 mm made the last 0.1 m drop so
late that the hip was 3 cm off at the last landing).

Constraints (iii)-(v) hold by construction of the curves. ε ‖D P_z‖² (second differences of
the swing heights, ε = ``SHAPE_WEIGHT``) only fixes the otherwise free shape; the residual
reported is ‖ṽ_H − ṗ_CoM,k+1(ζ_k)‖ alone. The lower bound on ṽ_Sw,z keeps the next step's
swing from starting into the ground; ϵ = ``LIFT_OFF_TOLERANCE`` (1 mm/s, a dip of well under a
micrometre before the swing curve turns up) because the exact bound 0 can be infeasible
together with the landing slope (measured: −2.7e-4 m/s was the best a re-planned step
reached). The landing-slope row bounds where the foot lands when it
reaches the ground a little early or late: a swing-height error δz at touchdown moves the
contact point by about σ δz along the ground, so a grazing touchdown (σ ≫ 1) turns a
millimetre of height error into centimetres of foothold error.

:func:`build_problem` builds the NLP of a stance (the ``nlpsol`` problem dict and the
evaluation of a solution); :data:`PARAMETERS` names its parameter vector p, which
:func:`pack_parameters` packs, :func:`unpack_parameters` splits and :func:`parameter_entries`
indexes; :func:`constraint_bounds` and :data:`CONSTRAINT_NAMES` give its rows' bounds and
names. The solver object around it is
:class:`~phasewalk.trajectory.algorithm2_solver.Algorithm2`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, TypeVar

import casadi as ca
import numpy as np

from phasewalk.model import KNEE, Biped, BipedFrame
from phasewalk.model.ik import leg_geometry
from phasewalk.packing import Layout, entries, layout_size, pack, unpack
from phasewalk.problem import Stance, Trajectory
from phasewalk.trajectory.bezier_polynomials import bezier
from phasewalk.trajectory.curves import (
    CLEARANCE_WINDOW,
    SWING_ADVANCE,
    SWING_DEGREE,
    clearance_matrix_symbolic,
    smoothness_matrix,
    swing_control_points,
)

__all__ = ["CONSTRAINT_NAMES", "EVALUATION", "KNEE_MARGIN", "LIFT_OFF_TOLERANCE", "N_G",
           "N_PARAMETERS", "N_X", "PARAMETERS", "REACH_PHASES", "SHAPE_WEIGHT", "SOLE_PHASES",
           "SOLE_RAMP", "SOLE_REACH_MARGIN", "build_problem", "constraint_bounds",
           "pack_parameters", "parameter_entries", "sole_subset_problem", "unpack_parameters"]

LIFT_OFF_TOLERANCE = 1e-3
"""ϵ: how fast the lifting (old stance) ankle may move down right after the impact [m/s]."""

SHAPE_WEIGHT = 1e-6
"""ε of the swing-shape regularization [1/s²·(m/s)²/m² ~ dimensionless weight]."""

REACH_PHASES = (0.2, 0.35, 0.5, 0.65, 0.8)
"""Phases s at which the swing ankle is kept within the swing leg's reach."""
KNEE_MARGIN = 0.1
"""Margin from the knee limits (straight, fully bent) for the reach constraint [rad]."""
SOLE_PHASES = tuple(float(s) for s in np.linspace(0.04, 0.96, 24))
"""Phases s at which the sole's box is kept clear of the terrain profile."""
SOLE_RAMP = 0.2
"""Fraction of the swing at each end over which the sole's clearance margin ramps up [-]."""
SOLE_REACH_MARGIN = 0.005
"""How far beyond the sole's toe and heel the terrain profile is dilated [m]."""
_NO_TERRAIN = {"sole_heights": np.full(len(SOLE_PHASES), -1e3), "swing_advance": SWING_ADVANCE}

PARAMETERS: Layout = (
    ("com_position", 3), ("com_velocity", 3), ("next_com_velocity", 3), ("stance_ankle", 3),
    ("landing", 3), ("lift_off", 3), ("lift_off_velocity", 3), ("duration", 1),
    ("clear_height", 1), ("hip_samples", 3 * len(REACH_PHASES)), ("clearance_window", 2),
    ("touchdown_slope", 1), ("swing_advance", 3), ("sole_heights", len(SOLE_PHASES)),
)
"""Names and sizes of the NLP parameter vector p, in order: the hip's pre-impact position
p_CoM,k(ζ_k⁻) − δ [m] (δ = ``NominalTrajectory.com_offset``), ṗ_CoM,k(ζ_k⁻) [m/s],
ṗ_CoM,k+1(ζ_k) [m/s], stance ankle p_foot,k [m], p_foot,k+1 [m],
lift-off ankle [m], ṽ_Sw,k−1 [m/s], T [s], max terrain height + clearance [m], the
nominal hip p_CoM,k − δ at the phases ``REACH_PHASES`` [m] (3 each), the clearance window
(s_a, s_b) in phase [-] (default ``CLEARANCE_WINDOW``), the landing slope bound σ [-]
(``Trajectory.max_touchdown_slope``), the horizontal fractions of the swing's P_2, P_3, P_4
between P_1 and P_5 [-] (default ``SWING_ADVANCE``, see :mod:`phasewalk.trajectory.curves`;
last but one), the heights h_j the ankle must keep at ``SOLE_PHASES``
for the sole to clear the ground [m] (default −1000: no ground; last)."""
N_PARAMETERS = layout_size(PARAMETERS)
"""Size of the parameter vector p."""

N_X = 6
"""Size of the decision vector x = (v_td (3) [m/s], free swing heights (3) [m])."""

CONSTRAINT_NAMES: tuple[str, ...] = tuple(
    ["post-impact swing velocity " + c for c in "xyz"]
    + ["post-impact trunk rate " + c for c in ("roll", "pitch", "yaw")]
    + [f"swing clearance control point {i} (m above the required height)"
       for i in range(SWING_DEGREE + 1)]
    + [f"swing leg reach at s = {s} (0 = fully bent, 1 = straight knee)"
       for s in REACH_PHASES]
    + ["landing slope (horizontal² − σ² vertical² touchdown speed) [m²/s²]"]
    + [f"sole clearance at s = {s:.2f} (m above the terrain profile)"
       for s in SOLE_PHASES])
"""What each row of the constraint vector g is, in order (for a failed solve's message)."""
N_G = len(CONSTRAINT_NAMES)
"""Size of the constraint vector g."""

EVALUATION: Layout = (("residual", 1), ("post_velocity", 9), ("impulse", 3), ("q", 12),
                      ("v_minus", 12), ("v_plus", 12))
"""The outputs of :func:`build_problem`'s evaluation, in order, as one vector: ‖ṽ_H −
ṗ_CoM,k+1(ζ_k)‖ [m/s], (ṽ_H, ṽ_Tr, ṽ_Sw) [m/s, rad/s, m/s], Λ [N·s], θ⁻ [m, rad], θ̇⁻ and
θ̇⁺ [m/s, rad/s]."""

_Vector = TypeVar("_Vector", np.ndarray, ca.SX, ca.MX)



def parameter_entries(name: str) -> slice:
    """The entries of the parameter vector p named ``name`` (see :data:`PARAMETERS`).

    Raises:
        ValueError: If :data:`PARAMETERS` has no entry ``name``.
    """
    return entries(PARAMETERS, name)


def unpack_parameters(p: _Vector) -> dict[str, _Vector]:
    """The named entries of a parameter vector p (numpy, SX or MX), by :data:`PARAMETERS`."""
    return unpack(PARAMETERS, p)


def pack_parameters(**values: Any) -> np.ndarray:
    """Pack named parameters (see :data:`PARAMETERS`) into the vector p
    (``clearance_window`` defaults to ``CLEARANCE_WINDOW``, ``swing_advance`` to
    ``SWING_ADVANCE`` and ``sole_heights`` to −1000 m: no ground).

    Raises:
        ProblemError: If an entry is missing or has the wrong size.
    """
    return pack(PARAMETERS, {"clearance_window": CLEARANCE_WINDOW, **_NO_TERRAIN, **values},
                "Algorithm2.parameters")


def constraint_bounds(settings: Trajectory) -> dict[str, np.ndarray]:
    """lbx, ubx, lbg, ubg for the settings (speeds are bounds, not baked in) [m/s, rad/s, -]."""
    vmax, wmax = settings.max_swing_velocity, settings.max_trunk_rate
    down = min(vmax, settings.max_touchdown_speed)
    lbx = np.array([-vmax, -vmax, -down, -np.inf, -np.inf, -np.inf])
    ubx = np.array([vmax, vmax, -settings.min_touchdown_speed, np.inf, np.inf, np.inf])
    n_hull = SWING_DEGREE + 1
    n_reach = len(REACH_PHASES)
    n_sole = len(SOLE_PHASES)
    lbg = np.r_[-vmax, -vmax, -LIFT_OFF_TOLERANCE, -wmax, -wmax, -wmax, np.zeros(n_hull),
                np.zeros(n_reach), -np.inf, np.zeros(n_sole)]
    ubg = np.r_[vmax, vmax, vmax, wmax, wmax, wmax, np.full(n_hull, np.inf),
                np.ones(n_reach), 0.0, np.full(n_sole, np.inf)]
    return {"lbx": lbx, "ubx": ubx, "lbg": lbg, "ubg": ubg}


def _reach(biped: Biped, side: Stance, ctrl: ca.SX, hips: ca.SX) -> ca.SX:
    """(‖p_Sw − hip joint‖² − d_min²)/(d_max² − d_min²) at the reach phases (trunk upright)."""
    geo = leg_geometry(biped, side)
    knee = (0 if side is Stance.LEFT else 3) + KNEE
    lo, hi = biped.joint_lower[knee], biped.joint_upper[knee]

    def dist2(angle: float) -> float:
        return geo.thigh**2 + geo.shank**2 + 2 * geo.thigh * geo.shank * np.cos(angle)

    d_min2, d_max2 = dist2(hi - KNEE_MARGIN), dist2(lo + KNEE_MARGIN)
    rows = []
    for j, s in enumerate(REACH_PHASES):
        joint = hips[3 * j:3 * j + 3] + ca.DM(geo.hip_offset)
        rows.append((ca.sumsqr(bezier(ctrl, s) - joint) - d_min2) / (d_max2 - d_min2))
    return ca.vertcat(*rows)


def _sole_rows(ctrl: ca.SX, named: dict[str, ca.SX]) -> ca.SX:
    """z_Sw(s_j) − h_j at ``SOLE_PHASES`` (module docstring) [m]."""
    heights = named["sole_heights"]
    return ca.vertcat(*[bezier(ctrl, s)[2] - heights[j] for j, s in enumerate(SOLE_PHASES)])


def _impact(biped: Biped, landing: Stance, q: ca.SX, v_minus: ca.SX) -> tuple[ca.SX, ca.SX]:
    """Δ_f of Eq. 11 as SX, the KKT system of ``Biped.impact_map`` solved symbolically (one
    flat expression graph instead of a linsol node: ~3× faster Hessians in IPOPT)."""
    _, _, jac, _ = biped.frame_kinematics(BipedFrame.ankle(landing))(q, v_minus)
    m = biped.mass_matrix()(q)
    kkt = ca.vertcat(ca.horzcat(m, -jac[:3, :].T), ca.horzcat(jac[:3, :], ca.SX.zeros(3, 3)))
    sol = ca.solve(kkt, ca.vertcat(m @ v_minus, ca.SX.zeros(3)))
    return sol[:12], sol[12:]


def build_problem(biped: Biped, stance: Stance) -> tuple[dict[str, ca.SX], ca.Function]:
    """The Algorithm 2 NLP of a robot and stance (module docstring).

    Args:
        biped: The robot.
        stance: Stance foot of the step (the landing foot is ``stance.other``).

    Returns:
        The ``nlpsol`` problem dict {x, p, f, g} (SX) and the Function
        ``algorithm2_eval_<stance>``: inputs ``x`` (6), ``p``; outputs ``residual`` [m/s],
        ``post_velocity`` (9), ``impulse`` (3), ``q`` (12), ``v_minus`` (12), ``v_plus`` (12).
    """
    landing = stance.other
    x = ca.SX.sym("x", N_X)
    p = ca.SX.sym("p", N_PARAMETERS)
    named = unpack_parameters(p)
    v_td, heights = x[:3], x[3:]
    p_out = ca.vertcat(named["com_position"], ca.SX.zeros(3), named["landing"])
    pd_out = ca.vertcat(named["com_velocity"], ca.SX.zeros(3), v_td)
    q, v_minus = biped.inverse_kinematics(stance)(p_out, pd_out, named["stance_ankle"])
    v_plus, impulse = _impact(biped, landing, q, v_minus)
    _, j_new, _ = biped.output_map(landing)(q, v_plus)
    post = j_new @ v_plus
    err = post[0:3] - named["next_com_velocity"]
    ctrl = swing_control_points(named["lift_off"], named["lift_off_velocity"], named["landing"],
                                v_td, heights, named["duration"], named["swing_advance"])
    z = ctrl[2, :].T
    window = named["clearance_window"]
    hull = clearance_matrix_symbolic(window[0], window[1]) @ z - named["clear_height"]
    shape = ca.DM(smoothness_matrix()) @ z
    f = ca.sumsqr(err) + SHAPE_WEIGHT * ca.sumsqr(shape)
    slope = ca.sumsqr(v_td[:2]) - named["touchdown_slope"] ** 2 * v_td[2] ** 2
    g = ca.vertcat(post[6:9], post[3:6], hull, _reach(biped, landing, ctrl, named["hip_samples"]),
                   slope, _sole_rows(ctrl, named))
    problem = {"x": x, "p": p, "f": f, "g": g}
    evaluate = ca.Function(f"algorithm2_eval_{stance.value}", [x, p],
                           [ca.norm_2(err), post, impulse, q, v_minus, v_plus],
                           ["x", "p"], [n for n, _ in EVALUATION])
    return problem, evaluate


def sole_subset_problem(problem: Mapping[str, ca.SX], k: int) -> dict[str, ca.SX]:
    """The NLP with only k of its sole-clearance rows, chosen by a parameter.

    g keeps every row before the sole rows and replaces the ``len(SOLE_PHASES)`` sole rows by
    S (z_Sw(s_j) − h_j)_j, S a k × ``len(SOLE_PHASES)`` selection matrix (one 1 per row)
    appended to p (column-major): the QP sub-problems of an SQP then have k instead of 24
    sole rows (the 6 × 43 problem's QR is dense, 49 × 49). A point this NLP solves is a
    solution of the full NLP when it passes the full NLP's KKT certificate with the
    dropped rows' multipliers zero (the sole rows are linear in x, so a row that holds with a
    zero multiplier changes neither stationarity nor feasibility).

    Args:
        problem: The Algorithm 2 problem dict (:attr:`Algorithm2.problem`).
        k: Number of sole rows kept.

    Returns:
        The problem dict {x, p, f, g}; bounds of its rows: those of the full problem's rows
        before the sole rows, then 0 ≤ row (k).
    """
    g, n = problem["g"], len(SOLE_PHASES)
    head = g.numel() - n
    select = ca.SX.sym("sole_rows", k, n)
    return {"x": problem["x"], "p": ca.vertcat(problem["p"], ca.vec(select)),
            "f": problem["f"], "g": ca.vertcat(g[:head], select @ g[head:])}
