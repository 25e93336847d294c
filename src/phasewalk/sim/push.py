r"""Impulsive pushes (Section 7.3): a hip velocity jump consistent with the stance contact.

A push Δ [m/s] on the hip is an impulse at the hip point, so with the stance ankle held the
post-push velocity solves

    min ½ (v⁺ − v)ᵀ M (v⁺ − v)   s.t.   J_H v⁺ = J_H v + Δ,   J_p v⁺ = 0,

Gauss's principle for an impulse at the hip plus the contact impulse at the stance ankle:
M (v⁺ − v) = J_Hᵀ λ_H + J_pᵀ λ_p. It is applied at the first control tick at which t ≥
``at_time`` or the CoM's x (estimate p_H + δ) ≥ ``at_x``.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from phasewalk.model.biped import Biped
from phasewalk.model.layout import BipedFrame
from phasewalk.problem import Push, Stance

__all__ = ["apply_push", "push_due"]


def push_due(push: Push, t: float, com_x: float) -> bool:
    """Whether a pending push fires at time t [s] with the CoM (estimate p_H + δ, see
    :class:`~phasewalk.trajectory.NominalTrajectory`) at x = ``com_x`` [m]."""
    if push.at_time is not None:
        return t >= push.at_time
    return push.at_x is not None and com_x >= push.at_x


def apply_push(biped: Biped, stance: Stance, q: np.ndarray, v: np.ndarray,
               delta: np.ndarray) -> np.ndarray:
    """v⁺ of the module docstring for a hip velocity jump ``delta`` [m/s] (3)."""
    model = biped.model
    data = model.createData()
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    j_hip = pin.getFrameJacobian(model, data, biped.frame_id(BipedFrame.HIP),
                                 pin.LOCAL_WORLD_ALIGNED)[:3]
    j_p = pin.getFrameJacobian(model, data, biped.frame_id(BipedFrame.ankle(stance)),
                               pin.LOCAL_WORLD_ALIGNED)[:3]
    mass = pin.crba(model, data, q)
    mass = np.triu(mass) + np.triu(mass, 1).T
    g = np.vstack([j_hip, j_p])
    kkt = np.block([[mass, -g.T], [g, np.zeros((6, 6))]])
    rhs = np.concatenate([mass @ v, j_hip @ v + np.asarray(delta, float), np.zeros(3)])
    return np.linalg.solve(kkt, rhs)[:12]
