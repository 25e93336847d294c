r"""Condition (A2) of Section 6 per step, from Algorithm 2's results.

(A2) asks that the hip velocity right after the impact at ζ_k, ṽ_H,k = J_r(θ⁺) θ̇⁺ (the new
stance's output rates under Δ_f of Eq. 11), equal the next step's planned CoM velocity
ṗ_CoM,k+1(ζ_k). Algorithm 2 minimizes the mismatch over the touchdown velocity; what it
cannot remove is the residual ṽ_H,k − ṗ_CoM,k+1(ζ_k) reported here. On a plan whose CoM
surface bends at the switch the residual is about the planned ż jump (a_k+1 − a_k) ẋ_s,k,
which the keyframe optimization keeps within ``planner.zdot_jump_max``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from phasewalk.trajectory.algorithm2_nlp import parameter_entries
from phasewalk.trajectory.nominal import NominalTrajectory, StepRecord

__all__ = ["A2Residual", "a2_residual", "a2_residuals"]


_COM_VELOCITY = parameter_entries("com_velocity")


@dataclass(frozen=True, slots=True)
class A2Residual:
    """The (A2) residual of one step k.

    Attributes:
        step: k (the impact is at ζ_k).
        vector: ṽ_H,k − ṗ_CoM,k+1(ζ_k) (x, y, z) [m/s].
        planned_jump: The planned CoM velocity jump ṗ_CoM,k+1(ζ_k) − ṗ_CoM,k(ζ_k⁻) (x, y, z)
            [m/s] (only z is non-zero for a plan of Algorithm 1).
    """

    step: int
    vector: tuple[float, float, float]
    planned_jump: tuple[float, float, float]

    @property
    def norm(self) -> float:
        """‖ṽ_H,k − ṗ_CoM,k+1(ζ_k)‖ [m/s] (Algorithm 2's residual)."""
        return float(np.linalg.norm(self.vector))


def a2_residual(record: StepRecord) -> A2Residual:
    """The (A2) residual of one Algorithm 2 step record."""
    vec = np.asarray(record.post_hip_velocity, float) - np.asarray(record.target_velocity, float)
    pre = np.asarray(record.parameters[_COM_VELOCITY], float)  # ṗ_CoM,k(ζ_k⁻)
    jump = np.asarray(record.target_velocity, float) - pre
    return A2Residual(record.index, tuple(float(c) for c in vec),  # type: ignore[arg-type]
                      tuple(float(c) for c in jump))  # type: ignore[arg-type]


def a2_residuals(nominal: NominalTrajectory) -> tuple[A2Residual, ...]:
    """The (A2) residual of every step of a nominal trajectory, in order of k."""
    return tuple(a2_residual(r) for r in nominal.steps)
