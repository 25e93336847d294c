"""Reduced-order planner: the PIPM (Section 3.1) and the keyframe planner (Algorithm 1, Def. 4)."""

from phasewalk.planner.keyframes import (
    Keyframes,
    Plan,
    StepPlan,
    keyframe_map,
    lateral_placement,
    plan,
    plan_from_state,
)
from phasewalk.planner.pipm import (
    apex_height,
    effective_foot,
    omega,
    omega_from_surface,
    orbital_energy,
    phase_curve,
    pipm_flow,
    surface_height,
    travel_time,
)

__all__ = [
    "Keyframes",
    "Plan",
    "StepPlan",
    "keyframe_map",
    "lateral_placement",
    "plan",
    "plan_from_state",
    "apex_height",
    "effective_foot",
    "omega",
    "omega_from_surface",
    "orbital_energy",
    "phase_curve",
    "pipm_flow",
    "surface_height",
    "travel_time",
]
