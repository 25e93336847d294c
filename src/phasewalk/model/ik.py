"""Inverse kinematics r⁻¹ of the output map (Algorithm 2: θ⁻ = r⁻¹(p), θ̇⁻ = (∂r/∂θ)⁻¹ ṗ).

With the stance constraint the 12 coordinates are pinned by the 9 outputs of Eq. 20 and the
stance-ankle position: the base coordinates are the hip position and trunk angles themselves,
and each leg follows from an analytic 3-link IK. With d the ankle seen from the hip joint in
trunk axes, R_x(φ) R_y(θ) ((0, 0, −L₁) + R_y(κ)(0, 0, −L₂)) = d gives

    φ = atan2(d_y, −d_z),   cos κ = (|d|² − L₁² − L₂²) / (2 L₁ L₂),  κ ∈ [0, π],
    θ = arg((−ρ + i d_x) · conj(u_z + i u_x)),  ρ = √(d_y² + d_z²),
    u = (−L₂ sin κ, −L₁ − L₂ cos κ),

the branch with the ankle below the hip roll axis in the leg plane (the walking one).

Velocities solve [J_r; J_p] v = [ṗ; 0] leg by leg (3×3 blocks, the base rows being trivial).
The casadi Functions are for NLPs and do no checks; :func:`solve_inverse_kinematics` checks
reach, joint limits and singularity and raises :class:`UnreachableError`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, cast

import casadi as ca
import numpy as np

from phasewalk.exceptions import ModelError, UnreachableError
from phasewalk.model.layout import LEG_JOINTS, PITCH, ROLL, YAW, BipedFrame, leg_slice
from phasewalk.problem import Stance

if TYPE_CHECKING:
    from phasewalk.model.biped import Biped

__all__ = ["LegGeometry", "build_inverse_kinematics", "build_leg_inverse_kinematics",
           "leg_geometry", "solve_inverse_kinematics"]

_LIMIT_TOL = 1e-9
_SINGULAR = 1e-6


@dataclass(frozen=True, slots=True)
class LegGeometry:
    """What the analytic leg IK needs.

    Attributes:
        hip_offset: Hip joint position in the trunk frame [m].
        thigh: Hip-to-knee length L₁ [m].
        shank: Knee-to-ankle length L₂ [m].
    """

    hip_offset: tuple[float, float, float]
    thigh: float
    shank: float


def leg_geometry(biped: Biped, side: Stance) -> LegGeometry:
    """Read one leg's geometry from the model, checking it has the shape the IK assumes
    (read once per robot and side and kept on it: every checked IK asks for it).

    Raises:
        ModelError: If the leg is not hip roll (x), hip pitch (y), knee (y) with straight
            links along −z.
    """
    return cast(LegGeometry, biped.cached(f"leg_geometry_{side.value}",
                                          lambda: _read_geometry(biped, side)))


def _read_geometry(biped: Biped, side: Stance) -> LegGeometry:
    model = biped.model
    ids = [model.getJointId(f"{side.value}_{j}") for j in LEG_JOINTS]
    types = [model.joints[i].shortname() for i in ids]
    place = [model.jointPlacements[i] for i in ids]
    ankle = model.frames[biped.frame_id(BipedFrame.ankle(side))].placement
    straight = all(np.allclose(p.rotation, np.eye(3)) for p in (*place, ankle))
    if (types != ["JointModelRX", "JointModelRY", "JointModelRY"] or not straight
            or np.linalg.norm(place[1].translation) > 1e-12
            or np.linalg.norm(place[2].translation[:2]) > 1e-12
            or np.linalg.norm(ankle.translation[:2]) > 1e-12):
        raise ModelError(f"{side.value} leg ({', '.join(types)}) is not hip roll (x), hip pitch "
                         "(y), knee (y) with links along -z: the analytic IK does not apply")
    off = place[0].translation
    return LegGeometry((float(off[0]), float(off[1]), float(off[2])),
                       float(-place[2].translation[2]), float(-ankle.translation[2]))


def _rotation(rpy: ca.SX) -> ca.SX:
    """R_z(yaw) R_y(pitch) R_x(roll) for rpy = (roll, pitch, yaw)."""
    cr, sr, cp, sp, cy, sy = (ca.cos(rpy[0]), ca.sin(rpy[0]), ca.cos(rpy[1]), ca.sin(rpy[1]),
                              ca.cos(rpy[2]), ca.sin(rpy[2]))
    rz = ca.vertcat(ca.horzcat(cy, -sy, 0), ca.horzcat(sy, cy, 0), ca.horzcat(0, 0, 1))
    ry = ca.vertcat(ca.horzcat(cp, 0, sp), ca.horzcat(0, 1, 0), ca.horzcat(-sp, 0, cp))
    rx = ca.vertcat(ca.horzcat(1, 0, 0), ca.horzcat(0, cr, -sr), ca.horzcat(0, sr, cr))
    return rz @ ry @ rx


def build_leg_inverse_kinematics(biped: Biped, side: Stance) -> ca.Function:
    """``leg_inverse_kinematics_<side>(hip[3], trunk_rpy[3], ankle[3]) -> (angles[3], reach[3])``.

    ``angles`` = (hip roll, hip pitch, knee) [rad]; ``reach`` = (|d| [m], ρ [m], cos κ) for
    the reachability checks.
    """
    g = leg_geometry(biped, side)
    hip, rpy, ankle = ca.SX.sym("hip", 3), ca.SX.sym("trunk_rpy", 3), ca.SX.sym("ankle", 3)
    d = _rotation(rpy).T @ (ankle - hip) - ca.DM(g.hip_offset)
    rho = ca.sqrt(d[1] ** 2 + d[2] ** 2)
    dist2 = d[0] ** 2 + rho**2
    cos_knee = (dist2 - g.thigh**2 - g.shank**2) / (2 * g.thigh * g.shank)
    knee = ca.acos(cos_knee)
    ux, uz = -g.shank * ca.sin(knee), -g.thigh - g.shank * ca.cos(knee)
    tz, tx = -rho, d[0]
    pitch = ca.atan2(tx * uz - tz * ux, tz * uz + tx * ux)
    roll = ca.atan2(d[1], -d[2])
    return ca.Function(f"leg_inverse_kinematics_{side.value}", [hip, rpy, ankle],
                       [ca.vertcat(roll, pitch, knee), ca.vertcat(ca.sqrt(dist2), rho, cos_knee)],
                       ["hip", "trunk_rpy", "ankle"], ["angles", "reach"])


def build_inverse_kinematics(biped: Biped, stance: Stance) -> ca.Function:
    """``inverse_kinematics_<stance>(p[9], p_dot[9], stance_ankle[3]) -> (q[12], v[12])``.

    ``p`` and ``p_dot`` are output positions and velocities in the order of Eq. 20;
    ``stance_ankle`` is the stance ankle point [m], held still.
    """
    p, pd, st = ca.SX.sym("p", 9), ca.SX.sym("p_dot", 9), ca.SX.sym("stance_ankle", 3)
    hip, rpy = p[0:3], p[3:6]
    q = ca.SX.zeros(12)
    q[0:3], q[YAW], q[PITCH], q[ROLL] = hip, rpy[2], rpy[1], rpy[0]
    targets = {stance: (st, ca.SX.zeros(3)), stance.other: (p[6:9], pd[6:9])}
    for side, (ankle, _) in targets.items():
        q[leg_slice(side)] = biped.leg_inverse_kinematics(side)(hip, rpy, ankle)[0]
    v = ca.SX.zeros(12)
    v[0:3], v[YAW], v[PITCH], v[ROLL] = pd[0:3], pd[5], pd[4], pd[3]
    for side, (_, vel) in targets.items():
        jac = biped.frame_kinematics(BipedFrame.ankle(side))(q, ca.SX.zeros(12))[2][:3, :]
        legs = leg_slice(side)
        v[legs] = ca.solve(jac[:, legs], vel - jac[:, 0:6] @ v[0:6])
    return ca.Function(f"inverse_kinematics_{stance.value}", [p, pd, st], [q, v],
                       ["p", "p_dot", "stance_ankle"], ["q", "v"], {"cse": True})


def solve_inverse_kinematics(biped: Biped, stance: Stance, p: np.ndarray, p_dot: np.ndarray,
                             stance_ankle: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """r⁻¹ with checks: the configuration and velocity that produce outputs (p, ṗ).

    Args:
        biped: The robot.
        stance: The stance foot.
        p: Outputs of Eq. 20: hip [m], trunk roll/pitch/yaw [rad], swing ankle [m] (9).
        p_dot: Their rates [m/s, rad/s] (9).
        stance_ankle: Stance ankle point [m] (3).

    Returns:
        q [m, rad] (12) and v [m/s, rad/s] (12).

    Raises:
        UnreachableError: If an ankle target is beyond the leg, level with the hip roll axis,
            needs a joint outside its limits, or sits at a singular (straight-knee) pose.
    """
    p, p_dot = np.asarray(p, dtype=float), np.asarray(p_dot, dtype=float)
    ankles = {stance: np.asarray(stance_ankle, dtype=float), stance.other: p[6:9]}
    for side, ankle in ankles.items():
        g = leg_geometry(biped, side)
        _, reach = biped.leg_inverse_kinematics(side)(p[0:3], p[3:6], ankle)
        dist, rho, _ = np.array(reach).ravel()
        if dist > g.thigh + g.shank + 1e-12:
            raise UnreachableError(f"{side.value} ankle target {ankle.tolist()} is {dist:.4f} m "
                                   f"from the hip joint: beyond the leg length "
                                   f"{g.thigh + g.shank:.4f} m")
        if rho < 1e-9:
            raise UnreachableError(f"{side.value} ankle target {ankle.tolist()} is level with "
                                   "the hip roll axis: hip roll is undefined")
    q, v = (np.array(x).ravel() for x in biped.inverse_kinematics(stance)(p, p_dot,
                                                                          ankles[stance]))
    names = [f"{s.value}_{j}" for s in (Stance.LEFT, Stance.RIGHT) for j in LEG_JOINTS]
    for name, value, lo, hi in zip(names, q[6:], biped.joint_lower, biped.joint_upper,
                                   strict=True):
        if not lo - _LIMIT_TOL <= value <= hi + _LIMIT_TOL:
            raise UnreachableError(f"{name} = {value:.4f} rad: outside its limits "
                                   f"[{lo:g}, {hi:g}] rad")
    for side in ankles:
        jac = np.array(biped.frame_kinematics(BipedFrame.ankle(side))(q, v)[2])[:3, leg_slice(side)]
        smin = np.linalg.svd(jac, compute_uv=False)[-1]
        if smin < _SINGULAR:
            raise UnreachableError(f"{side.value} leg is singular (smallest singular value "
                                   f"{smin:.2e} m/rad, knee straight): velocities undefined")
    return q, v
