"""Re-planning never worse than keeping the plan (issue 21): two lateral push-map cells.

Step 3 of ``problems/push_recovery.toml``, pushed at the push map's phases (``push_phases``),
each at the largest push the walk survives without re-planning to the map's horizon (the end
of step 5): −0.48 m/s at 81 % of the step and +0.28 m/s at 56 %. Before the adoption check
weighed what the sole cannot give, re-planning made both fall within the horizon: at 81 % a
re-plan moving foot 4 14 cm further out 81 ms before its landing (its references ask the sole
for a centre of pressure 0.6 m out: the controller's QP became infeasible 0.2 s later); at
56 % a follow-up re-plan in step 4 whose quicker step asks the foot to pull on the ground,
then one whose wider step lands at the edge of the leg's reach (the knee reached its limit
straight). Now both walks reach the horizon, the re-plans declined with their numbers.
"""

from __future__ import annotations

import dataclasses

import pytest

from phasewalk.planner import plan
from phasewalk.problem import Problem, Push, load_problem
from phasewalk.robustness.push_cells import push_phases
from phasewalk.sim import adoption
from phasewalk.sim.result import EventKind
from phasewalk.sim.walk import run_walk


@pytest.fixture(scope="module")
def problem(problems_dir) -> Problem:
    return load_problem(problems_dir / "push_recovery.toml")


def _walk(problem: Problem, phase: int, dy: float, replan: bool):
    nominal = plan(problem)
    _, x = push_phases(nominal, 3, 8)[phase]
    horizon = next(s for s in nominal.steps if s.index == 5).t_end - nominal.t_start
    pushed = problem.replace(push=Push((0.0, dy, 0.0), at_x=x))
    pushed = pushed.replace(simulation=dataclasses.replace(pushed.simulation, replan=replan))
    return run_walk(pushed, replan_on=replan, duration=horizon)


CELLS = [(6, -0.48, "the sole cannot give"), (4, 0.28, "the sole cannot give")]


@pytest.mark.parametrize("phase, dy, why", CELLS)
def test_replanning_reaches_the_horizon_at_the_off_limit(problem, phase, dy, why):
    """With the default re-planning the walk reaches the map's horizon; a re-plan was
    declined because the sole cannot give what its references ask."""
    walk = _walk(problem, phase, dy, True)
    assert walk.result.outcome.completed, walk.result.outcome.reason
    declined = " ".join(e.text for e in walk.result.events_of(EventKind.REPLAN_FAILED))
    assert why in declined


@pytest.mark.slow
@pytest.mark.parametrize("phase, dy, why", CELLS)
def test_without_replanning_the_walk_reaches_the_horizon(problem, phase, dy, why):
    """The reference: these are the cells' limits without re-planning."""
    assert _walk(problem, phase, dy, False).result.outcome.completed


@pytest.mark.slow
def test_without_the_shortfall_veto_the_walk_falls(problem, monkeypatch):
    """The veto is what keeps the −y walk up (the third pass's fall comes back)."""
    monkeypatch.setattr(adoption, "DEFAULT_RULE", adoption.AdoptionRule(contact_veto=False))
    walk = _walk(problem, 6, -0.48, True)
    assert not walk.result.outcome.completed
