"""Reduced-order planner: the PIPM (Section 3.1), the keyframe planner (Algorithm 1, Def. 4,
as one Function), the keyframe optimization for the legs' reach, the robust bundles and hybrid automaton (Section 4.1, Def. 1) and re-planning (Section 4.2)."""

from phasewalk.planner.automaton import (
    Automaton,
    Classification,
    Domain,
    Edge,
    Region,
    classifier,
)
from phasewalk.planner.bundles import (
    lateral_bundles,
    lateral_recovery_torque,
    orbital_deviation,
    sagittal_bundles,
    sagittal_recovery_torque,
)
from phasewalk.planner.keyframe_optimization import (
    KeyframeChange,
    KeyframeResult,
    LegReach,
    optimize_keyframes,
)
from phasewalk.planner.keyframes import (
    Keyframes,
    Plan,
    StepPlan,
    keyframe_map,
    lateral_placement,
    plan,
    plan_from_state,
    plan_keyframes,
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
from phasewalk.planner.replan import (
    ReplanResult,
    ReplanSolver,
    ReplanWeights,
    pushed_state,
    solve_replan,
)
from phasewalk.planner.replan_nlp import (
    ReplanNLP,
    pack_parameters,
    replan_parameters,
    replan_solver,
)
from phasewalk.planner.state_space_planner import algorithm1

__all__ = [
    "algorithm1",
    "KeyframeChange",
    "KeyframeResult",
    "LegReach",
    "optimize_keyframes",
    "plan_keyframes",
    "Automaton",
    "Classification",
    "Domain",
    "Edge",
    "Region",
    "classifier",
    "lateral_bundles",
    "lateral_recovery_torque",
    "orbital_deviation",
    "sagittal_bundles",
    "sagittal_recovery_torque",
    "ReplanNLP",
    "ReplanResult",
    "ReplanWeights",
    "ReplanSolver",
    "pack_parameters",
    "pushed_state",
    "replan_parameters",
    "replan_solver",
    "solve_replan",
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
