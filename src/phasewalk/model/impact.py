r"""The touchdown impact map Δ_f of Eq. 11: a rigid 3D point impulse at the landing ankle.

With J the landing ankle point's linear Jacobian (world frame),

    [M, −Jᵀ; J, 0] [v⁺; Λ] = [M v⁻; 0],

so the landing ankle stops (J v⁺ = 0) and Λ is the ground impulse on it [N·s]. Positions are
continuous, q⁺ = q⁻; the mode swap is only a relabelling (the landing foot becomes the stance
foot, Stance.other), because q holds absolute coordinates of the floating base.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from phasewalk.model.layout import BipedFrame
from phasewalk.model.numeric import NumericModel
from phasewalk.problem import Stance

if TYPE_CHECKING:
    from phasewalk.model.biped import Biped

__all__ = ["build_impact_map", "pinocchio_impact"]


def build_impact_map(biped: Biped, landing: Stance) -> ca.Function:
    """``impact_map_<landing>(q[12], v_minus[12]) -> (v_plus[12], impulse[3])`` (Eq. 11).

    Args:
        biped: The robot.
        landing: The foot that touches down (the stance foot after the impact).
    """
    def pieces() -> ca.Function:
        q, v = biped.symbols()
        _, _, jac, _ = biped.frame_kinematics(BipedFrame.ankle(landing))(q, v)
        m = biped.mass_matrix()(q)
        kkt = ca.vertcat(ca.horzcat(m, -jac[:3, :].T), ca.horzcat(jac[:3, :], ca.SX.zeros(3, 3)))
        return ca.Function(f"impact_kkt_{landing.value}", [q, v], [kkt, m @ v], ["q", "v"],
                           ["K", "momentum"], {"cse": True})

    kkt_fn = biped.cached(f"impact_kkt_{landing.value}", pieces)
    q, v = ca.MX.sym("q", 12), ca.MX.sym("v_minus", 12)
    kkt, momentum = kkt_fn(q, v)
    sol = ca.solve(kkt, ca.vertcat(momentum, ca.MX.zeros(3)), "qr")
    return ca.Function(f"impact_map_{landing.value}", [q, v], [sol[:12], sol[12:]],
                       ["q", "v_minus"], ["v_plus", "impulse"])


def pinocchio_impact(biped: Biped, landing: Stance, q: np.ndarray, v_minus: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray]:
    """The same impact from Pinocchio's numeric ``impulseDynamics`` (restitution 0;
    :meth:`phasewalk.model.numeric.NumericModel.impact`).

    Returns:
        v⁺ [m/s, rad/s] (12) and the impulse on the landing ankle, world frame [N·s] (3).
    """
    return NumericModel(biped).impact(landing, q, v_minus)
