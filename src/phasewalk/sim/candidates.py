r"""The re-plans the supervisor weighs at a disturbance (Section 4.2: keyframe, CoM surface,
switching instant, horizon, and the lateral footholds).

At a detected disturbance the supervisor (:mod:`phasewalk.sim.supervisor`) computes candidate
re-plans and, with ``replanning.adoption = "predicted"`` or ``strategy = "auto"``, adopts the
one predicted best on the full-order robot (:mod:`phasewalk.sim.prospects`) if it beats the
plan in effect. The candidates, in order:

* each configured NLP (strategy, H) from the disturbed state, its lateral feet by Algorithm 1's
  synchronization (the paper's re-plan; with ``adoption = "always"`` only the first is used);
* when judged, the same NLP from the sagittal part of the state, its lateral feet re-placed from
  the disturbed lateral state over the rest of the walk
  (:func:`~phasewalk.planner.recapture.recapture_lateral`, "lateral capture");
* when judged, the plan in effect's footholds and keyframes through the disturbed sagittal state
  (its switching instants re-timed) with lateral capture: the candidate that needs no NLP, and
  the one left when the NLP finds no re-plan.

A candidate that cannot be built is an entry of ``errors`` (the supervisor's event text).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from phasewalk.exceptions import PhasewalkError
from phasewalk.planner.keyframes import Plan
from phasewalk.planner.recapture import capture_replan
from phasewalk.planner.replan import ReplanSolver
from phasewalk.problem import Planner, Replanning, ReplanStrategy

__all__ = ["WIDTH_CAPS", "Candidate", "candidates"]

WIDTH_CAPS = (0.5, 0.4, 0.3)
"""Largest step widths the lateral-capture candidates place with [m] (capped by
``replanning.step_width_max``): wider catches more of a push, narrower keeps the hip roll
(±0.6 rad on the bundled robot) and the leg's reach; the prediction chooses."""


@dataclass(frozen=True, slots=True)
class Candidate:
    """One candidate re-plan.

    Attributes:
        name: What it re-designs, e.g. ``"keyframe (H = 1) + lateral capture"``.
        plan: The new plan.
        cost: The re-planning NLP's optimal cost (0 without the NLP) [-].
        strategy: The NLP's strategy (the problem's for the candidate without NLP).
        horizon: The NLP's H (0 without the NLP).
    """

    name: str
    plan: Plan
    cost: float
    strategy: ReplanStrategy
    horizon: int


def candidates(solvers: Mapping[tuple[ReplanStrategy, int], ReplanSolver], plan: Plan,
               planner: Planner, replanning: Replanning, t: float, start: Sequence[float],
               step: int, swing_foot: Sequence[float], judged: bool, errors: list[str]
               ) -> Iterator[Candidate]:
    """The candidate re-plans at a disturbance (module docstring), lazily.

    Args:
        solvers: The prebuilt NLPs by (strategy, H).
        plan: The plan in effect.
        planner: Planner settings.
        replanning: Re-planning settings (bounds).
        t: Time of the disturbed state [s].
        start: The disturbed CoM state (x, y, z, ẋ, ẏ, ż) [m, m/s].
        step: Current step index k.
        swing_foot: The swing ankle's reference position now [m].
        judged: Whether the prediction chooses (adds the lateral-capture candidates).
        errors: Where the reasons of the candidates that could not be built go.
    """
    for (strategy, h), solver in solvers.items():
        name = f"{strategy.value} (H = {h})"
        settings = dataclasses.replace(replanning, strategy=strategy, horizon=h)
        try:
            result = solver.solve(plan, planner, settings, t, start, step=step,
                                  swing_foot=np.asarray(swing_foot))
        except PhasewalkError as e:
            errors.append(f"{name}: {e}" if judged else str(e))
        else:
            yield Candidate(name, result.plan, result.cost, strategy, h)
    if not judged:
        return
    for (strategy, h), solver in solvers.items():
        name = f"{strategy.value} (H = {h}) + lateral capture"
        try:
            plans, cost = capture_replan(plan, planner, replanning, t, start, step,
                                         solver=solver, swing_foot=swing_foot,
                                         width_caps=WIDTH_CAPS)
        except PhasewalkError as e:
            errors.append(f"{name}: {e}")
        else:
            for cap, new in plans:
                yield Candidate(f"{name} (widths ≤ {cap:.2f} m)", new, cost, strategy, h)
    name = "footholds kept, switches re-timed + lateral capture"
    try:
        plans, cost = capture_replan(plan, planner, replanning, t, start, step,
                                     swing_foot=swing_foot, width_caps=WIDTH_CAPS)
    except PhasewalkError as e:
        errors.append(f"{name}: {e}")
    else:
        for cap, new in plans:
            yield Candidate(f"{name} (widths ≤ {cap:.2f} m)", new, cost, replanning.strategy, 0)
