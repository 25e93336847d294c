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
from Pinocchio's numeric algorithms (:class:`PinocchioTerms`), independently of the CasADi
QP data of :mod:`phasewalk.control.qp`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from phasewalk.model.biped import Biped
from phasewalk.model.layout import ACTUATED, PITCH, ROLL, YAW, BipedFrame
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


@dataclass(frozen=True, slots=True)
class StanceTerms:
    """The model terms at one state for one stance foot (world frame).

    Attributes:
        M: Joint-space inertia (12×12).
        h: Nonlinear effects C v + g [N, N·m] (12).
        J_p: Stance-ankle linear Jacobian (3×12).
        jdot_p_v: J̇_p v [m/s²] (3).
        J_omega: Stance-shank angular Jacobian (3×12).
        r: Outputs of Eq. 20 (9).
        J_r: Output Jacobian (9×12).
        jdot_r_v: J̇_r v (9).
    """

    M: np.ndarray
    h: np.ndarray
    J_p: np.ndarray
    jdot_p_v: np.ndarray
    J_omega: np.ndarray
    r: np.ndarray
    J_r: np.ndarray
    jdot_r_v: np.ndarray


class PinocchioTerms:
    """Evaluates :class:`StanceTerms` with Pinocchio's numeric algorithms (one workspace)."""

    __slots__ = ("_data", "_fid", "_model", "_zero")

    def __init__(self, biped: Biped) -> None:
        self._model = biped.model
        self._data = biped.model.createData()
        self._zero = np.zeros(biped.nv)
        self._fid = {frame: biped.frame_id(frame) for frame in BipedFrame}

    def __call__(self, stance: Stance, q: np.ndarray, v: np.ndarray) -> StanceTerms:
        """The terms at (q, v) with ``stance`` as the stance foot."""
        model, data = self._model, self._data
        pin.forwardKinematics(model, data, q, v, self._zero)
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        mass = pin.crba(model, data, q)
        mass = np.triu(mass) + np.triu(mass, 1).T
        h = np.array(pin.nonLinearEffects(model, data, q, v))
        frames = {}
        for frame in (BipedFrame.HIP, BipedFrame.ankle(stance), BipedFrame.ankle(stance.other)):
            fid = self._fid[frame]
            jac = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
            acc = pin.getFrameClassicalAcceleration(model, data, fid,
                                                    pin.LOCAL_WORLD_ALIGNED).linear
            frames[frame] = (np.array(data.oMf[fid].translation), jac, np.array(acc))
        hip, j_hip, a_hip = frames[BipedFrame.HIP]
        _, j_st, a_st = frames[BipedFrame.ankle(stance)]
        sw, j_sw, a_sw = frames[BipedFrame.ankle(stance.other)]
        eye = np.eye(12)
        r = np.concatenate([hip, [q[ROLL], q[PITCH], q[YAW]], sw])
        j_r = np.vstack([j_hip[:3], eye[[ROLL, PITCH, YAW]], j_sw[:3]])
        jd_r = np.concatenate([a_hip, np.zeros(3), a_sw])
        return StanceTerms(mass, h, j_st[:3].copy(), a_st, j_st[3:].copy(), r, j_r, jd_r)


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
