r"""Numeric stance-constrained dynamics for the simulator: Pinocchio, Baumgarte, RK4.

In single support the stance ankle is a 3D point contact (``model/contact.py``):

    [M, −J_pᵀ; J_p, 0] [v̇; f] = [Sᵀτ + J_ωᵀτ_ankle − h; −J̇_p v − 2α J_p v − β² (p_a − p̄_a)],

the last two terms being Baumgarte's drift stabilization: an integrator only keeps
J_p v̇ + J̇_p v = 0, so the ankle position p_a and velocity J_p v drift from the anchor p̄_a
(where the foot was placed) and 0 by the truncation error; the terms make that error obey
ë + 2α ė + β² e = 0 (critically damped for α = β; the defaults 20 1/s give a 50 ms time
constant, slow against the RK4 step and fast against a step). With a consistent initial state
the error is O(h⁴) per step, so the terms do practically no work and the energy test holds.

M, h, J_p and J̇_p v come from Pinocchio's numeric ``computeAllTerms`` and frame Jacobian /
classical acceleration, and the KKT system is solved by Pinocchio's contact
``forwardDynamics``, with one workspace reused across calls.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from phasewalk.model.biped import Biped
from phasewalk.model.layout import ACTUATED, BipedFrame
from phasewalk.problem import Stance

__all__ = ["BAUMGARTE", "StanceDynamics"]

BAUMGARTE = 20.0
"""Default α = β of the drift stabilization [1/s]."""


class StanceDynamics:
    """Single-support forward dynamics of the biped with one workspace.

    Args:
        biped: The robot.
        alpha: Baumgarte velocity gain α [1/s].
        beta: Baumgarte position gain β [1/s].
    """

    __slots__ = ("_ankle", "_data", "_gen", "_model", "_zero", "alpha", "anchor", "beta",
                 "biped", "stance")

    def __init__(self, biped: Biped, alpha: float = BAUMGARTE, beta: float = BAUMGARTE) -> None:
        self.biped = biped
        self.alpha = alpha
        self.beta = beta
        self._model = biped.model
        self._data = biped.model.createData()
        self._zero = np.zeros(biped.nv)
        self._gen = np.zeros(biped.nv)
        self._ankle = {s: biped.frame_id(BipedFrame.ankle(s)) for s in Stance}
        self.stance = Stance.LEFT
        self.anchor = np.zeros(3)

    def set_stance(self, stance: Stance, anchor: np.ndarray) -> None:
        """Make ``stance`` the stance foot, held at ``anchor`` (world ankle position) [m]."""
        self.stance = stance
        self.anchor = np.array(anchor, dtype=float)

    def __call__(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, tau_ankle: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
        """(v̇ [12], ground force on the stance ankle [N] (3)) at (q, v) under (τ, τ_ankle)."""
        model, data = self._model, self._data
        fid = self._ankle[self.stance]
        pin.computeAllTerms(model, data, q, v)  # M, h and the joint Jacobians
        pin.forwardKinematics(model, data, q, v, self._zero)  # accelerations at v̇ = 0
        jac = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        acc = pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED).linear
        pos = pin.updateFramePlacement(model, data, fid).translation
        jp = jac[:3]
        gen = self._gen
        gen[:] = jac[3:].T @ tau_ankle
        gen[ACTUATED] += tau
        drift = acc + 2.0 * self.alpha * (jp @ v) + self.beta ** 2 * (pos - self.anchor)
        # Pinocchio's KKT: M v̇ + h = gen + J_pᵀ λ, J_p v̇ = −drift; λ = the ground force.
        vdot = pin.forwardDynamics(model, data, gen, jp, drift, 0.0)
        return np.array(vdot), np.array(data.lambda_c)

    def rk4(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, tau_ankle: np.ndarray,
            step: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One classical Runge-Kutta step of (q̇, v̇) = (v, f(q, v, u)) with u held constant.

        Returns:
            q, v after ``step`` [s], and the contact force at the start of the step [N].
        """
        a1, force = self(q, v, tau, tau_ankle)
        half = 0.5 * step
        q2, v2 = q + half * v, v + half * a1
        a2, _ = self(q2, v2, tau, tau_ankle)
        q3, v3 = q + half * v2, v + half * a2
        a3, _ = self(q3, v3, tau, tau_ankle)
        q4, v4 = q + step * v3, v + step * a3
        a4, _ = self(q4, v4, tau, tau_ankle)
        sixth = step / 6.0
        return (q + sixth * (v + 2.0 * v2 + 2.0 * v3 + v4),
                v + sixth * (a1 + 2.0 * a2 + 2.0 * a3 + a4), force)

    def energy(self, q: np.ndarray, v: np.ndarray) -> float:
        """Total mechanical energy ½ vᵀM v + potential [J]."""
        model, data = self._model, self._data
        kinetic = pin.computeKineticEnergy(model, data, q, v)
        return float(kinetic + pin.computePotentialEnergy(model, data, q))

    def ankle(self, side: Stance, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World position [m] and linear velocity [m/s] of one ankle."""
        model, data = self._model, self._data
        fid = self._ankle[side]
        pin.forwardKinematics(model, data, q, v)
        pos = np.array(pin.updateFramePlacement(model, data, fid).translation)
        vel = np.array(pin.getFrameVelocity(model, data, fid, pin.LOCAL_WORLD_ALIGNED).linear)
        return pos, vel
