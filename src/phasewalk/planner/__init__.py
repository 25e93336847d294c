"""Reduced-order planner: the PIPM (Section 3.1) and the keyframe planner (Algorithm 1, Def. 4)."""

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
