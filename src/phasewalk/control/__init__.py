"""Low-level control: input-output linearization as a torque QP, and its stability analysis."""

from phasewalk.control.stability import (
    ImpactRecord,
    LyapunovConstants,
    PostImpactAnalysis,
    closed_loop_matrix,
    lyapunov_constants,
    post_impact_analysis,
)

__all__ = [
    "ImpactRecord",
    "LyapunovConstants",
    "PostImpactAnalysis",
    "closed_loop_matrix",
    "lyapunov_constants",
    "post_impact_analysis",
]
