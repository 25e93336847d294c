"""phasewalk: robust non-periodic legged locomotion planning and control.

Layers (top to bottom): problem → planner (PIPM, keyframes, bundles, automaton, re-planning) →
model (full-order biped) → trajectory (Algorithm 2) → control (torque QP) → sim → outputs.
"""

from phasewalk.exceptions import PhasewalkError, ProblemError
from phasewalk.problem import Problem, load_problem

__all__ = ["PhasewalkError", "Problem", "ProblemError", "load_problem"]
__version__ = "0.1.0"
