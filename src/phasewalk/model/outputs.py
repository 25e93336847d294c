"""The output map r(q) of Eq. 20 and the touchdown guard of Section 5.1.

For stance foot s the nine outputs are, in order,

    r(q) = (r_H, r_Tr, r_Sw) = (hip position [m] (3), trunk roll, pitch, yaw [rad] (3),
                                swing-ankle position [m] (3)),

the hip being the trunk origin (hip midpoint), which the paper uses in place of the CoM.
Because q̇ = v, J_r = ∂r/∂q and J̇_r v = ∂(J_r v)/∂q · v.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import casadi as ca

from phasewalk.model.layout import PITCH, ROLL, YAW, BipedFrame
from phasewalk.problem import Stance

if TYPE_CHECKING:
    from phasewalk.model.biped import Biped

__all__ = ["OUTPUT_NAMES", "build_guard", "build_output_map", "output_expressions"]

OUTPUT_NAMES = ("hip_x", "hip_y", "hip_z", "trunk_roll", "trunk_pitch", "trunk_yaw",
                "swing_x", "swing_y", "swing_z")
"""Names of the nine components of r, in order."""


def output_expressions(biped: Biped, stance: Stance, q: ca.SX, v: ca.SX
                       ) -> tuple[ca.SX, ca.SX, ca.SX]:
    """r(q) [9], J_r(q) [9×12] and J̇_r v [9] as SX expressions of the given symbols."""
    hip, _, j_hip, jd_hip = biped.frame_kinematics(BipedFrame.HIP)(q, v)
    sw, _, j_sw, jd_sw = biped.frame_kinematics(BipedFrame.ankle(stance.other))(q, v)
    eye = ca.SX.eye(12)
    r = ca.vertcat(hip, q[ROLL], q[PITCH], q[YAW], sw)
    jac = ca.vertcat(j_hip[:3, :], eye[ROLL, :], eye[PITCH, :], eye[YAW, :], j_sw[:3, :])
    jdot_v = ca.vertcat(jd_hip[:3], ca.SX.zeros(3), jd_sw[:3])
    return r, jac, jdot_v


def build_output_map(biped: Biped, stance: Stance) -> ca.Function:
    """``output_map_<stance>(q[12], v[12]) -> (r[9], J_r[9×12], jdot_r_v[9])`` (Eq. 20)."""
    q, v = biped.symbols()
    r, jac, jdot_v = output_expressions(biped, stance, q, v)
    return ca.Function(f"output_map_{stance.value}", [q, v], [r, jac, jdot_v], ["q", "v"],
                       ["r", "J_r", "jdot_r_v"], {"cse": True})


def build_guard(biped: Biped, stance: Stance) -> ca.Function:
    """``guard_<stance>(q, v, terrain_height) -> (height, vertical_velocity)`` (Section 5.1).

    ``height`` = z_sw(q) − terrain height under the swing ankle [m]; ``vertical_velocity`` =
    ż_sw [m/s]. Touchdown is the zero crossing of ``height`` with ``vertical_velocity`` < 0.
    """
    q, v = biped.symbols()
    terrain = ca.SX.sym("terrain_height")
    pos, _, jac, _ = biped.frame_kinematics(BipedFrame.ankle(stance.other))(q, v)
    vz = jac[2, :] @ v
    return ca.Function(f"guard_{stance.value}", [q, v, terrain], [pos[2] - terrain, vz],
                       ["q", "v", "terrain_height"], ["height", "vertical_velocity"],
                       {"cse": True})
