r"""The input-output linearizing tracking law of Section 5.2, in closed form (numpy).

For stance foot s, the outputs y = r(q) − p(t) of Eq. 20 are driven by the PD law
v = −K_P y − K_D ẏ: the commanded output acceleration is

    r̈_des = p̈ − K_P y − K_D ẏ,      ẏ = J_r v − ṗ,

and the stance-constrained dynamics (``model/contact.py``) give, for the 24 unknowns
x = (v̇ [12], τ [6], τ_ankle [3], f [3]), the square linear system

    M v̇ − Sᵀτ − J_ωᵀτ_ankle − J_pᵀ f = −h          (12 rows, Eq. 10 with the contact)
    J_p v̇                            = −J̇_p v      (3 rows, the stance ankle stays put)
    J_r v̇                            = r̈_des − J̇_r v (9 rows, input-output linearization)

whose solution is the closed form u_f = (∂h/∂θ M⁻¹ B)⁻¹ (…) of Section 5.2 (the decoupling
matrix D of ``model.contact`` is invertible over the walking workspace). Here every term comes
from Pinocchio's numeric algorithms (:class:`PinocchioTerms`, on
:class:`phasewalk.model.numeric.NumericModel`), independently of the CasADi
QP data of :mod:`phasewalk.control.qp`.
"""

from __future__ import annotations

import numpy as np

from phasewalk.model.biped import Biped
from phasewalk.model.layout import ACTUATED
from phasewalk.model.numeric import NumericModel, StanceTerms
from phasewalk.problem import Stance

__all__ = [
    "FORCE",
    "N_VARS",
    "TAU",
    "TAU_ANKLE",
    "VDOT",
    "PinocchioTerms",
    "StanceTerms",
    "closed_form_law",
    "gain_vector",
]

VDOT, TAU, TAU_ANKLE, FORCE = slice(0, 12), slice(12, 18), slice(18, 21), slice(21, 24)
"""Slices of the 24 decision variables x = (v̇, τ, τ_ankle, f)."""
N_VARS = 24


def gain_vector(k: float | np.ndarray) -> np.ndarray:
    """The diagonal of K_P or K_D as a 9-vector (a scalar means k·I)."""
    arr = np.asarray(k, dtype=float)
    return np.full(9, float(arr)) if arr.ndim == 0 else arr.reshape(9).copy()


class PinocchioTerms:
    """Evaluates :class:`~phasewalk.model.numeric.StanceTerms` with Pinocchio's numeric
    algorithms (:meth:`phasewalk.model.numeric.NumericModel.stance_terms`, one workspace)."""

    __slots__ = ("_numeric",)

    def __init__(self, biped: Biped) -> None:
        self._numeric = NumericModel(biped)

    def __call__(self, stance: Stance, q: np.ndarray, v: np.ndarray) -> StanceTerms:
        """The terms at (q, v) with ``stance`` as the stance foot."""
        return self._numeric.stance_terms(stance, q, v)


def closed_form_law(terms: StanceTerms, v: np.ndarray, p: np.ndarray, dp: np.ndarray,
                    ddp: np.ndarray, kp: float | np.ndarray, kd: float | np.ndarray
                    ) -> np.ndarray:
    """Solve the square system of the module docstring.

    Args:
        terms: Model terms at the current state.
        v: Velocity [m/s, rad/s] (12).
        p: Nominal outputs p(t) (9).
        dp: ṗ(t) (9).
        ddp: p̈(t) (9).
        kp: K_P (scalar or diagonal) [1/s²].
        kd: K_D (scalar or diagonal) [1/s].

    Returns:
        x = (v̇ [12], τ [6], τ_ankle [3], f [3]) (24), see :data:`VDOT` etc.
    """
    y = terms.r - p
    dy = terms.J_r @ v - dp
    r_des = ddp - gain_vector(kp) * y - gain_vector(kd) * dy
    kkt = np.zeros((N_VARS, N_VARS))
    kkt[:12, VDOT] = terms.M
    kkt[ACTUATED, TAU] = -np.eye(6)
    kkt[:12, TAU_ANKLE] = -terms.J_omega.T
    kkt[:12, FORCE] = -terms.J_p.T
    kkt[12:15, VDOT] = terms.J_p
    kkt[15:24, VDOT] = terms.J_r
    rhs = np.concatenate([-terms.h, -terms.jdot_p_v, r_des - terms.jdot_r_v])
    return np.linalg.solve(kkt, rhs)
