r"""Discrete events of the hybrid simulation: touchdown location, impact, failures, reset map.

Touchdown is the guard G_f of Section 5.1 for the foothold the swing foot lands on: the swing
ankle height above that foothold's terrain height crosses 0 with negative vertical velocity.
Within a sub-step that crosses it, the crossing instant is located by a safeguarded Newton
iteration on the sub-step length s (each iterate re-integrates one RK4 step of length s from
the sub-step's start; the Newton step is height / ż, kept inside the sign-change bracket,
bisection otherwise) until its time correction is below the tolerance.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from phasewalk.exceptions import SimulationError

from phasewalk.model.biped import Biped
from phasewalk.model.impact import pinocchio_impact
from phasewalk.problem import Stance
from phasewalk.sim.dynamics import StanceDynamics
from phasewalk.planner.keyframes import StepPlan
from phasewalk.sim.reference import StepReference

__all__ = [
    "FailureLimits",
    "OutputResetMap",
    "ResetMap",
    "apply_impact",
    "locate_touchdown",
    "output_state",
]


@dataclass(frozen=True, slots=True)
class FailureLimits:
    """Thresholds of the failure checks.

    Attributes:
        min_hip_height: Smallest hip height above the stance foothold [m].
        max_trunk_tilt: Largest |trunk roll| or |trunk pitch| [rad].
        joint_tolerance: How far past a joint limit counts as exceeding it [rad].
        contact_tolerance: Slack on the contact margins before a violation counts [N, m, N·m].
    """

    min_hip_height: float = 0.3
    max_trunk_tilt: float = 1.0
    joint_tolerance: float = 1e-3
    contact_tolerance: float = 1e-6


def locate_touchdown(dyn: StanceDynamics, q: np.ndarray, v: np.ndarray, tau: np.ndarray,
                     tau_ankle: np.ndarray, step: float, terrain: float, tolerance: float
                     ) -> tuple[float, np.ndarray, np.ndarray]:
    """The sub-step length s ∈ (0, step] at which the swing ankle reaches the terrain.

    Args:
        dyn: The dynamics (stance set).
        q: State at the sub-step's start (swing ankle above the terrain) (12).
        v: Velocity there (12).
        tau: Held hip/knee torques [N·m] (6).
        tau_ankle: Held stance-ankle torques [N·m] (3).
        step: Sub-step length whose end is at or below the terrain [s].
        terrain: Terrain height of the landing foothold [m].
        tolerance: Bound on the error of s [s].

    Returns:
        s [s] and the state (q, v) at s.
    """
    swing = dyn.stance.other
    lo, hi = 0.0, step
    s = step
    q_s, v_s, _ = dyn.rk4(q, v, tau, tau_ankle, s)
    for _ in range(60):
        pos, vel = dyn.ankle(swing, q_s, v_s)
        height = pos[2] - terrain
        if height > 0.0:
            lo = s
        else:
            hi = s
        newton = s - height / vel[2] if vel[2] < 0.0 else np.nan
        converged = abs(height / vel[2]) < 0.5 * tolerance if vel[2] < 0.0 else False
        if converged and height <= 0.0 or hi - lo < tolerance:
            break
        s = newton if lo < newton < hi else 0.5 * (lo + hi)
        q_s, v_s, _ = dyn.rk4(q, v, tau, tau_ankle, s)
    return s, q_s, v_s


def apply_impact(biped: Biped, landing: Stance, q: np.ndarray, v_minus: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The rigid impact Δ_f of Eq. 11 at the landing ankle (Pinocchio ``impulseDynamics``).

    Returns:
        v⁺ (12) and the ground impulse on the landing ankle [N·s] (3).
    """
    return pinocchio_impact(biped, landing, q, v_minus)


def output_state(biped: Biped, stance: Stance, q: np.ndarray, v: np.ndarray,
                 p: np.ndarray, dp: np.ndarray) -> np.ndarray:
    """x_f = (y, ẏ) = (r(q) − p, J_r v − ṗ) of Eq. 12 for ``stance`` (18)."""
    r, jr, _ = biped.output_map(stance)(q, v)
    r = np.asarray(r).ravel()
    dr = np.asarray(jr) @ v
    return np.concatenate([r - p, dr - dp])


class OutputResetMap:
    """Δ_{f,x}(t, x_f⁻) of Eq. 12: the impact seen in output-error coordinates.

    For the impact nearest in time to t: rebuild (q⁻, v⁻) from p_k(t) + y⁻, ṗ_k(t) + ẏ⁻ by
    IK with the step's actual stance-ankle position, apply Δ_f (landing foot = the next stance),
    and return (r_{k+1}(q⁺) − p_{k+1}(t), J_r v⁺ − ṗ_{k+1}(t)).

    Args:
        biped: The robot.
        reference: The per-step references the run tracked.
        impacts: (T_k, step plan of k, step plan of k+1, stance ankle of k, the references in
            effect at T_k) per impact — a re-plan later in the run does not change them.
    """

    __slots__ = ("_impacts", "biped")

    def __init__(self, biped: Biped,
                 impacts: list[tuple[float, StepPlan, StepPlan, np.ndarray, StepReference]]
                 ) -> None:
        self.biped = biped
        self._impacts = list(impacts)

    def __call__(self, t: float, x_minus: np.ndarray) -> np.ndarray:
        """x_f⁺ (18) for the pre-impact output error x_f⁻ (18) at time t [s]."""
        if not self._impacts:
            raise SimulationError("reset map: the run had no impact to evaluate it at")
        _, before, after, ankle, reference = min(self._impacts, key=lambda i: abs(i[0] - t))
        p, dp, _ = reference(before, t)
        q, v = self.biped.solve_inverse_kinematics(before.stance, p + x_minus[:9],
                                                   dp + x_minus[9:], ankle)
        landing = before.stance.other
        v_plus, _ = apply_impact(self.biped, landing, q, v)
        p2, dp2, _ = reference(after, t)
        return output_state(self.biped, landing, q, v_plus, p2, dp2)


ResetMap = Callable[[float, np.ndarray], np.ndarray]
