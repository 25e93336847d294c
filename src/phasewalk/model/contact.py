r"""The stance-constrained dynamics of single support (Assumption 2, Section 5.2).

The stance ankle is a 3D point contact and its three torques act between the ground and the
stance shank, so with u = (τ [6], τ_ankle [3])

    M v̇ + h = Sᵀ τ + J_ωᵀ τ_ankle + J_pᵀ f,      J_p v̇ + J̇_p v = 0,

where S selects the hip and knee joints (q[6:12]), J_ω is the stance shank's angular-velocity
Jacobian and J_p the stance ankle point's linear Jacobian (both world frame), and f the ground
force on the ankle [N]. Solving the KKT system
``[M, −J_pᵀ; J_p, 0] [v̇; f] = [B u − h; −J̇_p v]`` with B = [Sᵀ, J_ωᵀ] gives v̇ = A u + a
and the output accelerations r̈ = J_r v̇ + J̇_r v = D u + d: D is the decoupling matrix
(∂h/∂θ M⁻¹ B of Section 5.2 under the contact constraint).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from phasewalk.model.layout import ACTUATED, BipedFrame
from phasewalk.model.numeric import NumericModel
from phasewalk.model.outputs import output_expressions
from phasewalk.problem import Stance

if TYPE_CHECKING:
    from phasewalk.model.biped import Biped

__all__ = [
    "build_decoupling",
    "build_stance_constraint",
    "build_stance_dynamics",
    "pinocchio_stance_dynamics",
]

_LINSOL = "qr"


def build_stance_constraint(biped: Biped, stance: Stance) -> ca.Function:
    """``stance_constraint_<stance>(q, v) -> (J_p[3×12], jdot_p_v[3], J_omega[3×12])``."""
    q, v = biped.symbols()
    _, _, jac, jdot_v = biped.frame_kinematics(BipedFrame.ankle(stance))(q, v)
    return ca.Function(f"stance_constraint_{stance.value}", [q, v],
                       [jac[:3, :], jdot_v[:3], jac[3:, :]], ["q", "v"],
                       ["J_p", "jdot_p_v", "J_omega"], {"cse": True})


def _kkt(biped: Biped, stance: Stance) -> ca.Function:
    """SX pieces: (q, v) -> (K [15×15], B [12×9], h [12], jdot_p_v [3], J_r, jdot_r_v)."""
    def build() -> ca.Function:
        q, v = biped.symbols()
        jp, jdv, jw = biped.stance_constraint(stance)(q, v)
        m = biped.mass_matrix()(q)
        h = biped.nonlinear_effects()(q, v)
        kkt = ca.vertcat(ca.horzcat(m, -jp.T), ca.horzcat(jp, ca.SX.zeros(3, 3)))
        sel = ca.SX.zeros(12, 6)
        sel[ACTUATED, :] = ca.SX.eye(6)
        b = ca.horzcat(sel, jw.T)
        _, jr, jdr = output_expressions(biped, stance, q, v)
        return ca.Function(f"stance_kkt_{stance.value}", [q, v], [kkt, b, h, jdv, jr, jdr],
                           ["q", "v"], ["K", "B", "h", "jdot_p_v", "J_r", "jdot_r_v"],
                           {"cse": True})
    return biped.cached(f"stance_kkt_{stance.value}", build)


def build_stance_dynamics(biped: Biped, stance: Stance) -> ca.Function:
    """``stance_dynamics_<stance>(q, v, tau[6], tau_ankle[3]) -> (vdot[12], force[3])``.

    Forward dynamics under the stance point contact; ``force`` is the ground force on the
    stance ankle in the world frame [N].
    """
    q, v = ca.MX.sym("q", 12), ca.MX.sym("v", 12)
    tau, tau_ankle = ca.MX.sym("tau", 6), ca.MX.sym("tau_ankle", 3)
    kkt, b, h, jdv, _, _ = _kkt(biped, stance)(q, v)
    sol = ca.solve(kkt, ca.vertcat(b @ ca.vertcat(tau, tau_ankle) - h, -jdv), _LINSOL)
    return ca.Function(f"stance_dynamics_{stance.value}", [q, v, tau, tau_ankle],
                       [sol[:12], sol[12:]], ["q", "v", "tau", "tau_ankle"], ["vdot", "force"])


def build_decoupling(biped: Biped, stance: Stance) -> ca.Function:
    """``decoupling_<stance>(q, v) -> (D[9×9], drift[9])`` with r̈ = D (τ, τ_ankle) + drift."""
    q, v = ca.MX.sym("q", 12), ca.MX.sym("v", 12)
    kkt, b, h, jdv, jr, jdr = _kkt(biped, stance)(q, v)
    rhs = ca.horzcat(ca.vertcat(b, ca.MX.zeros(3, 9)), ca.vertcat(-h, -jdv))
    sol = ca.solve(kkt, rhs, _LINSOL)
    acc = jr @ sol[:12, :]
    return ca.Function(f"decoupling_{stance.value}", [q, v], [acc[:, :9], acc[:, 9] + jdr],
                       ["q", "v"], ["D", "drift"])


def pinocchio_stance_dynamics(biped: Biped, stance: Stance, q: np.ndarray, v: np.ndarray,
                              tau: np.ndarray, tau_ankle: np.ndarray
                              ) -> tuple[np.ndarray, np.ndarray]:
    """The stance-constrained forward dynamics from Pinocchio's numeric algorithms
    (:meth:`phasewalk.model.numeric.NumericModel.stance_dynamics`).

    Args:
        biped: The robot.
        stance: The stance foot.
        q: Configuration [m, rad] (12).
        v: Velocity [m/s, rad/s] (12).
        tau: Hip and knee torques [N·m] (6).
        tau_ankle: Stance-ankle torques on the shank, world frame [N·m] (3).

    Returns:
        v̇ [m/s², rad/s²] (12) and the ground force on the stance ankle, world frame [N] (3).
    """
    return NumericModel(biped).stance_dynamics(stance, q, v, tau, tau_ankle)
