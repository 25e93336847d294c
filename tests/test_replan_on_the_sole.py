"""Re-plans on the sole (issue 21): a lateral push that no point-foot candidate can take.

Push 14 of ``sims/random_pushes.py``'s seed-0 set: (+0.037, +0.549) m/s at t = 1.5104 s in
step 3 of ``problems/push_recovery.toml`` (a left stance; the push is towards the stance
foot). Without re-planning the left hip roll leaves its range 0.49 s later; with the
point-foot candidates (session 5's re-planning) every candidate's pre-impact pose is out of the
legs' reach and the walk falls the same way; with the default candidates a re-plan planned
about step 3's pivot moved 38 mm sideways on the sole (``StepPlan.cop``) is adopted and the
walk completes.
"""

from __future__ import annotations

import pytest

from phasewalk.problem import Problem, Push, load_problem
from phasewalk.sim import candidates
from phasewalk.sim.result import EventKind
from phasewalk.sim.walk import run_walk

PUSH = Push((0.03674888320624556, 0.5493659377959097, 0.0), at_time=1.510440646430017)


@pytest.fixture(scope="module")
def pushed(problems_dir) -> Problem:
    return load_problem(problems_dir / "push_recovery.toml").replace(push=PUSH)


def test_without_replanning_the_hip_roll_leaves_its_range(pushed: Problem) -> None:
    off = run_walk(pushed, replan_on=False).result
    assert not off.outcome.completed and "hip_roll" in off.outcome.reason


def test_point_foot_candidates_are_all_out_of_reach(pushed: Problem, monkeypatch) -> None:
    monkeypatch.setattr(candidates, "COP_FRACTION", (0.0, 0.0))
    walk = run_walk(pushed, replan_on=True)
    assert not walk.result.outcome.completed and not walk.replans
    failed = walk.result.events_of(EventKind.REPLAN_FAILED)
    assert failed and "out of the legs' reach" in failed[0].text


def test_a_replan_on_the_sole_is_adopted_and_the_walk_completes(pushed: Problem) -> None:
    walk = run_walk(pushed, replan_on=True)
    assert walk.result.outcome.completed
    first = walk.replans[0]
    assert first.step == 3
    s3 = next(s for s in first.plan.steps if s.index == 3)
    # lateral only, towards the push (+y), within the enforced sole's 55 mm
    assert s3.cop[0] == 0.0 and 0.0 < s3.cop[1] <= 0.055
    event = walk.result.events_of(EventKind.REPLAN)[0]
    assert "on the sole" in event.text
