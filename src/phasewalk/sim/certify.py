"""The stability certificate of a simulated run (Section 5.3 on the run's own impacts).

Glue between a :class:`~phasewalk.sim.result.SimResult` and
:func:`~phasewalk.control.certificate.stability_report`: the Lyapunov constants chosen for the
problem's gains and the plan's shortest step, the run's impacts and reset map, its initial
error, and the landing swing ankle's reference speed at each ζ_k read from the logged
references.
"""

from __future__ import annotations

import numpy as np

from phasewalk.control.certificate import (
    SWING_Z,
    StabilityReport,
    stability_report,
    unavailable,
)
from phasewalk.control.stability import certifying_constants
from phasewalk.exceptions import PhasewalkError, SimulationError
from phasewalk.planner.keyframes import Plan
from phasewalk.problem import Problem
from phasewalk.sim.result import SimResult

__all__ = ["certify_run", "guard_speed"]


def guard_speed(result: SimResult, step: int, zeta: float) -> float:
    """ṗ_z of the swing ankle's reference at ζ_k, from the last three ticks of step k [m/s].

    A quadratic through the logged references p_z(t_i) of the step's last three ticks,
    differentiated at ζ_k (second-order accurate in the tick spacing).

    Raises:
        SimulationError: If the run logged fewer than three ticks of the step.
    """
    idx = np.flatnonzero(result.step == step)
    if idx.size < 3:
        raise SimulationError(f"step {step}: {idx.size} logged ticks, need 3 to read the "
                              "swing reference's landing speed")
    last = idx[-3:]
    t, z = result.t[last] - zeta, result.p_ref[last, SWING_Z]
    coeff = np.polyfit(t, z, 2)
    return float(coeff[1])


def certify_run(problem: Problem, plan: Plan, result: SimResult,
                a2_tolerance: float = 0.02) -> StabilityReport:
    """The run's stability report (see :mod:`phasewalk.control.certificate`).

    Args:
        problem: Gives the gains K_P, K_D.
        plan: The nominal plan; its shortest step chooses the Lyapunov equation's shift.
        result: The run.
        a2_tolerance: Largest (A2) residual counted as (A2) met [m/s].
    """
    step_time = min(s.t_end - s.t_start for s in plan.steps)
    constants = certifying_constants(problem.control.kp, problem.control.kd, step_time)
    if result.reset_map is None or len(result.t) == 0:
        return unavailable(constants, "the run has no reset map or no ticks", step_time,
                           a2_tolerance)
    impacts = result.impacts
    initial = (float(result.t[0]), np.concatenate([result.y[0], result.dy[0]]))
    try:
        speeds = [guard_speed(result, i.step, i.nominal_time) for i in impacts]
        return stability_report(constants, impacts, result.reset_map, initial, speeds,
                                step_time=step_time, a2_tolerance=a2_tolerance)
    except PhasewalkError as e:  # e.g. a perturbed pre-impact state out of the legs' reach
        return unavailable(constants, f"the reset map could not be evaluated: {e}", step_time,
                           a2_tolerance)
