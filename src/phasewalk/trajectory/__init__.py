"""Middle layer (Section 6): Algorithm 2 and the nominal swing-ankle and trunk trajectories.

:func:`generate` turns a plan into a :class:`NominalTrajectory` whose ``outputs`` Function
gives p(t), ṗ(t), p̈(t) of Eq. 20; :func:`regenerate` re-plans from a step on.
"""

from phasewalk.trajectory.algorithm2_nlp import LIFT_OFF_TOLERANCE, PARAMETERS
from phasewalk.trajectory.algorithm2_solver import (
    Algorithm2,
    StepSolution,
    Touchdown,
    algorithm2,
)
from phasewalk.trajectory.bezier_polynomials import (
    bernstein,
    bezier,
    bezier_derivatives,
    subdivision_matrix,
)
from phasewalk.trajectory.curves import (
    CLEARANCE_WINDOW,
    SWING_DEGREE,
    TRUNK_DEGREE,
    swing_control_points,
    trunk_control_points,
)
from phasewalk.trajectory.nominal import (
    STEP_REFERENCE,
    WINDOW_EDGE,
    NominalTrajectory,
    StepRecord,
    generate,
    hip_offset,
    initial_swing_foot,
    step_outputs,
)
from phasewalk.trajectory.regeneration import complete, extend, regenerate
from phasewalk.trajectory.solver_options import default_options

__all__ = [
    "CLEARANCE_WINDOW",
    "LIFT_OFF_TOLERANCE",
    "PARAMETERS",
    "STEP_REFERENCE",
    "WINDOW_EDGE",
    "SWING_DEGREE",
    "TRUNK_DEGREE",
    "Algorithm2",
    "NominalTrajectory",
    "StepRecord",
    "StepSolution",
    "Touchdown",
    "algorithm2",
    "bernstein",
    "bezier",
    "bezier_derivatives",
    "complete",
    "extend",
    "default_options",
    "generate",
    "hip_offset",
    "initial_swing_foot",
    "regenerate",
    "step_outputs",
    "subdivision_matrix",
    "swing_control_points",
    "trunk_control_points",
]
