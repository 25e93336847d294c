r"""The whole-body CoM relative to the hip in the nominal walking posture.

The paper tracks the hip position as the CoM ("the legs are much lighter ... than the trunk").
The robot of Section 7 carries 18 of its 38 kg in the legs, so its CoM sits well below the hip
(the legs hang under it) and ahead of it (the knees bend forward): about (+0.04, 0, −0.10) m
at a 0.6 m hip height. A PIPM plan for the hip then has the wrong ω (Eq. 5 with the hip's
height instead of the CoM's) and the stance ankle pays for the difference with a centre of
pressure several centimetres off the foot's centre — most of what a real sole can give.

:func:`com_offset` is δ = c(q) − p_H in the nominal posture: stance and swing ankles on the
ground straight under their hip joints, trunk upright, the whole-body CoM ``com_height``
above the ground. The trajectory generator uses it to turn the planned CoM into hip references,
p_H(t) = p_CoM(t) − δ (:class:`~phasewalk.problem.HipReference`).
"""

from __future__ import annotations

import numpy as np

from phasewalk.exceptions import UnreachableError
from phasewalk.model.biped import Biped
from phasewalk.model.ik import leg_geometry
from phasewalk.problem import Stance

__all__ = ["com_offset", "nominal_posture"]

_ITERATIONS = 50
_TOL = 1e-10  # [m] fixed-point tolerance on the hip height


def nominal_posture(biped: Biped, hip_height: float) -> np.ndarray:
    """q of the nominal posture with the hip ``hip_height`` above flat ground [m] (12).

    Both ankles are under their hip joints (y = hip y ± the hip joint's lateral offset),
    the trunk is upright and the knees bend forward; the left foot is the stance foot.

    Raises:
        UnreachableError: If the legs cannot reach the ground from that height.
    """
    ankles = {}
    for side in (Stance.LEFT, Stance.RIGHT):
        off = leg_geometry(biped, side).hip_offset
        ankles[side] = np.array([off[0], off[1], 0.0])
    p = np.r_[0.0, 0.0, hip_height, np.zeros(3), ankles[Stance.RIGHT]]
    q, _ = biped.solve_inverse_kinematics(Stance.LEFT, p, np.zeros(9), ankles[Stance.LEFT])
    return q


def com_offset(biped: Biped, com_height: float) -> np.ndarray:
    """δ = c(q) − p_H [m] (3) in the nominal posture whose CoM is ``com_height`` above ground.

    The hip height h solves h + δ_z(h) = ``com_height`` (fixed-point iteration; δ_z changes
    by millimetres per centimetre of h, so it contracts fast).

    Args:
        biped: The robot.
        com_height: Height of the whole-body CoM above the ground [m].

    Raises:
        UnreachableError: If no reachable posture has its CoM that high.
    """
    com = biped.center_of_mass()
    hip = float(com_height)
    delta = np.zeros(3)
    for _ in range(_ITERATIONS):
        try:
            q = nominal_posture(biped, hip)
        except UnreachableError as e:
            raise UnreachableError(f"no nominal posture has its CoM {com_height:.4g} m above "
                                   f"the ground (hip height {hip:.4g} m): {e}") from None
        delta = np.array(com(q)).ravel() - q[:3]
        new = float(com_height - delta[2])
        if abs(new - hip) < _TOL:
            return delta
        hip = new
    raise UnreachableError(f"CoM offset for a CoM height of {com_height:.4g} m did not "
                           f"converge (hip height {hip:.6g} m)")  # pragma: no cover
