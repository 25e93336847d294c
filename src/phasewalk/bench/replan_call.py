"""Bench rows of the re-planning NLP's own call on the re-plan path: the generated solver
called through a one-call buffer with arrays (``ReplanSolver``'s default,
:func:`phasewalk.buffered.call_named_once`) beside the same solver called with DM
arguments (``buffered=False``), on the same pushes in the same run
(:func:`phasewalk.bench.replan.suite` calls it with its events)."""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np

from phasewalk.bench.core import Row, Timing
from phasewalk.exceptions import ReplanError
from phasewalk.planner import ReplanSolver
from phasewalk.problem import Problem
from phasewalk.sim.replan_record import Solvers
from phasewalk.trajectory import NominalTrajectory

__all__ = ["nlp_call_rows"]


def nlp_call_rows(problem: Problem, nominal: NominalTrajectory, gen: Solvers,
                  events: Sequence[tuple[float, np.ndarray]], rounds: int) -> list[Row]:
    """Thread CPU time of one cold re-plan (``ReplanSolver.solve``: parameters, the generated
    NLP, its KKT certificate, Algorithm 1 and the plan) from each event's state (t, CoM state;
    the swing foot of the nominal reference), the buffered and the DM call alternating per
    event after one untimed round of each. An event a solver finds infeasible is not a sample
    of that solver (both solvers refuse the same events: the same NLP, the same values)."""
    r, g = problem.replanning, problem.planner.gravity
    solvers = {"buffered": ReplanSolver(r.horizon, r.strategy, g, gen.replan),
               "dm": ReplanSolver(r.horizon, r.strategy, g, gen.replan, buffered=False)}
    times: dict[str, list[float]] = {k: [] for k in solvers}
    for i in range(rounds + 1):
        for t, start in events:
            swing = nominal.step_reference(3, t)[0][6:9]
            for name, solver in solvers.items():
                solver.forget()
                c0 = time.thread_time()
                try:
                    solver.solve(nominal.plan, problem.planner, r, t, start, step=3,
                                 swing_foot=swing)
                except ReplanError:
                    continue
                if i:
                    times[name].append(time.thread_time() - c0)
    return [Row(f"re-plan NLP + plan on the re-plan path, generated solver called through a "
                f"one-call buffer with arrays ({len(events)} pushes of step 3, cold), thread CPU",
                Timing.of(times["buffered"]), "the same solver called with DM arguments, "
                "thread CPU", Timing.of(times["dm"]))]
