"""The problem's choices: the enums its fields take.

The stance, contact model, engine, ground, hip reference, re-planning strategy and the
supervisor's options (latency model, adoption, trigger, start state).
"""

from __future__ import annotations

import enum

__all__ = [
    "Adoption",
    "ContactModel",
    "EngineKind",
    "Ground",
    "HipReference",
    "LatencyModel",
    "ReplanStart",
    "ReplanStrategy",
    "ReplanTrigger",
    "Stance",
]


class ContactModel(enum.Enum):
    """How the stance foot's contact limits are treated by the controller and simulator."""

    ASSUMED = "assumed"
    """Assumption 2: the foot stays flat and static; limits are only monitored."""
    ENFORCED = "enforced"
    """Friction, unilateral force and centre-of-pressure limits are QP constraints."""


class EngineKind(enum.Enum):
    """Which physics engine the simulation runs on."""

    PINOCCHIO = "pinocchio"
    """phasewalk's own: the ideal foot (a rigid point contact, rigid impacts), RK4."""
    MUJOCO = "mujoco"
    """MuJoCo: feet with mass on ankle hinges, box soles in soft contact with the terrain."""


class Ground(enum.Enum):
    """What the ground between footholds is (the terrain of the MuJoCo engine and of the
    sole-clearance constraint)."""

    STEPS = "steps"
    """Each foothold's height holds to halfway to its neighbours; a vertical riser there."""


class HipReference(enum.Enum):
    """How the trajectory generator turns the planned CoM p_CoM(t) into the hip output's
    reference p_H(t)."""

    COM_OFFSET = "com_offset"
    """p_H = p_CoM − δ, δ the robot's CoM relative to its hip in the nominal posture
    (:func:`phasewalk.model.posture.com_offset`): the plan is the whole-body CoM's."""
    COM = "com"
    """p_H = p_CoM: the paper's light-leg approximation (the hip is the CoM)."""


class Stance(enum.Enum):
    """The discrete modes of H_PSP (Def. 1): which foot is the stance foot."""

    LEFT = "left"
    RIGHT = "right"

    @property
    def other(self) -> Stance:
        """The opposite stance (the mode after a touchdown)."""
        return Stance.RIGHT if self is Stance.LEFT else Stance.LEFT


class ReplanStrategy(enum.Enum):
    """Re-planning strategies of Section 4.2."""

    NONE = "none"
    KEYFRAME = "keyframe"
    """Re-design the next keyframe: sagittal foot placement and apex velocity (Fig. 7)."""
    COM_SURFACE = "com_surface"
    """Re-design the next CoM surface, hence ω (Fig. 6); footholds kept, the apex velocity
    follows the new surface."""
    SWITCHING_INSTANT = "switching_instant"
    """Shift the contact switching instant (the next foot placement only)."""
    COMBINED = "combined"
    """Keyframes and CoM surfaces together."""
    AUTO = "auto"
    """The run-time supervisor chooses, at each disturbance, among keyframe (H = 1) and CoM
    surface (H = 1, 2) re-plans the one with the best predicted prospects on the full-order
    robot (``sim.supervisor.AUTO_CANDIDATES``), and adopts it only if predicted better than
    the plan in effect (whatever ``adoption`` says)."""


class LatencyModel(enum.Enum):
    """When a re-plan's references take effect in the simulated loop."""

    FIXED = "fixed"
    """``replanning.latency`` after the detection (0: at once, the computer of the paper)."""
    MEASURED = "measured"
    """After the wall time the re-plan took on this machine (detection → references)."""


class Adoption(enum.Enum):
    """Which computed re-plans the run-time supervisor adopts."""

    ALWAYS = "always"
    """Every successful re-plan (the paper's supervisor)."""
    PREDICTED = "predicted"
    """Only a re-plan predicted to do better on the full-order robot than the plan in effect
    (``sim.prospects``: joint, centre-of-pressure margins from the measured state)."""


class ReplanTrigger(enum.Enum):
    """Which detected disturbances the run-time supervisor re-plans for."""

    OUTSIDE_R = "outside_r"
    """Those whose measured state lies outside R (Section 4.2)."""
    DETECTION = "detection"
    """Every detected one (the adoption check decides whether the re-plan is taken)."""


class ReplanStart(enum.Enum):
    """The CoM state a re-plan starts from."""

    NOMINAL_JUMP = "nominal_jump"
    """The plan's CoM at the detection plus the detected velocity jump (Section 7.3's pushed
    state; the tracking error before the push stays the controller's)."""
    MEASURED = "measured"
    """The measured CoM state (p_H + δ, ṗ_H)."""
