r"""The one home of phasewalk's numeric Pinocchio assembly: M, h, frame Jacobians, the stance
KKT solve, the impact.

Everything symbolic in phasewalk (the QP data, the generated tick and RK4 steps) is checked
against, or falls back to, these numeric terms from Pinocchio's own algorithms, with one
workspace per :class:`NumericModel`:

- :meth:`NumericModel.stance_terms` — M, h, J_p, J̇_p v, J_ω and the outputs r, J_r, J̇_r v of
  Eq. 20 (the closed-form law of ``control.linearization`` and the QP tests);
- :meth:`NumericModel.stance_dynamics` — the stance-constrained forward dynamics
  ``[M, −J_pᵀ; J_p, 0] [v̇; f] = [Sᵀτ + J_ωᵀτ_ankle − h; −J̇_p v − drift]`` by Pinocchio's
  contact ``forwardDynamics`` (the simulator, with Baumgarte's drift terms; the model tests,
  without);
- :meth:`NumericModel.ankle` — an ankle's world position and velocity (the guard);
- :meth:`NumericModel.impact` — the rigid impact Δ_f of Eq. 11 by ``impulseDynamics``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from phasewalk.model.layout import ACTUATED, PITCH, ROLL, YAW, BipedFrame
from phasewalk.problem import Stance

if TYPE_CHECKING:
    from phasewalk.model.biped import Biped

__all__ = ["NumericModel", "StanceTerms"]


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


class NumericModel:
    """Pinocchio's numeric algorithms on the biped, with one workspace (module docstring).

    Args:
        biped: The robot.
    """

    __slots__ = ("_data", "_fid", "_gen", "_model", "_zero")

    def __init__(self, biped: Biped) -> None:
        self._model = biped.model
        self._data = biped.model.createData()
        self._zero = np.zeros(biped.nv)
        self._gen = np.zeros(biped.nv)
        self._fid = {frame: biped.frame_id(frame) for frame in BipedFrame}

    def stance_terms(self, stance: Stance, q: np.ndarray, v: np.ndarray) -> StanceTerms:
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

    def stance_dynamics(self, stance: Stance, q: np.ndarray, v: np.ndarray, tau: np.ndarray,
                        tau_ankle: np.ndarray, anchor: np.ndarray | None = None,
                        alpha: float = 0.0, beta: float = 0.0
                        ) -> tuple[np.ndarray, np.ndarray]:
        """The stance-constrained forward dynamics, with Baumgarte's drift terms
        2α J_p v + β² (p_a − anchor) when α, β > 0 (``sim.dynamics``).

        Args:
            stance: The stance foot.
            q: Configuration [m, rad] (12).
            v: Velocity [m/s, rad/s] (12).
            tau: Hip and knee torques [N·m] (6).
            tau_ankle: Stance-ankle torques on the shank, world frame [N·m] (3).
            anchor: Where the stance ankle is held [m] (3); None for its current position.
            alpha: Baumgarte velocity gain α [1/s].
            beta: Baumgarte position gain β [1/s].

        Returns:
            v̇ [m/s², rad/s²] (12) and the ground force on the stance ankle, world frame [N] (3).
        """
        model, data = self._model, self._data
        fid = self._fid[BipedFrame.ankle(stance)]
        pin.computeAllTerms(model, data, q, v)  # M, h and the joint Jacobians
        pin.forwardKinematics(model, data, q, v, self._zero)  # accelerations at v̇ = 0
        jac = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        acc = pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED).linear
        jp = jac[:3]
        gen = self._gen
        gen[:] = jac[3:].T @ np.asarray(tau_ankle, float)
        gen[ACTUATED] += np.asarray(tau, float)
        drift = acc + 2.0 * alpha * (jp @ v)
        if anchor is not None and beta != 0.0:
            pos = pin.updateFramePlacement(model, data, fid).translation
            drift = drift + beta ** 2 * (pos - anchor)
        # Pinocchio's KKT: M v̇ + h = gen + J_pᵀ λ, J_p v̇ = −drift; λ = the ground force.
        vdot = pin.forwardDynamics(model, data, gen, jp, drift, 0.0)
        return np.array(vdot), np.array(data.lambda_c)

    def ankle(self, side: Stance, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World position [m] and linear velocity [m/s] of one ankle."""
        model, data = self._model, self._data
        fid = self._fid[BipedFrame.ankle(side)]
        pin.forwardKinematics(model, data, q, v)
        pos = np.array(pin.updateFramePlacement(model, data, fid).translation)
        vel = np.array(pin.getFrameVelocity(model, data, fid, pin.LOCAL_WORLD_ALIGNED).linear)
        return pos, vel

    def impact(self, landing: Stance, q: np.ndarray, v_minus: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
        """The rigid impact Δ_f at the landing ankle (``impulseDynamics``, restitution 0).

        Returns:
            v⁺ [m/s, rad/s] (12) and the impulse on the landing ankle, world frame [N·s] (3).
        """
        model, data = self._model, self._data
        fid = self._fid[BipedFrame.ankle(landing)]
        jac = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)[:3, :]
        v_plus = pin.impulseDynamics(model, data, q, v_minus, jac, 0.0, 0.0)
        return np.array(v_plus), np.array(data.impulse_c)

    def energy(self, q: np.ndarray, v: np.ndarray) -> float:
        """Total mechanical energy ½ vᵀM v + potential [J]."""
        model, data = self._model, self._data
        kinetic = pin.computeKineticEnergy(model, data, q, v)
        return float(kinetic + pin.computePotentialEnergy(model, data, q))
