"""The Section 7.3 push under the ``enforced`` contact model: what the measurements support.

Measured (x = 0.7 m, H = 1): the push lands 86 % through step 3, 76 ms before ζ_3, with the
swing ankle 0.22 m from foot 4 (2.8 m/s average needed, swing_speed_max = 3 m/s). Without
re-planning the walk survives pushes up to 0.65 m/s (fails at 0.66 m/s: right hip-roll limit
at 3.52 s).
The swing-reach constraint leaves the COM_SURFACE re-plan infeasible at every magnitude
(ω_k+1 would have to exceed omega_max), so the walk keeps the plan; the KEYFRAME re-plan is
feasible at 0.1-0.3 m/s only (completes at 0.1, fails at 0.2 and 0.3 m/s). No sagittal magnitude was
found that re-planning survives and no re-planning fails, so none is asserted for the sagittal
push.

The contrast exists laterally: a −y CoM velocity jump at x = 0.7 m. Bisected to 0.01 m/s, the
smallest magnitude that the walk survives with re-planning and fails without is 0.06 m/s:
without re-planning the walk falls in step 4 (left knee joint limit at 2.31 s); with keyframe
re-planning the lateral footholds are re-searched (foot 4 from y = −0.091 to −0.114 m) and the
walk completes all 7 steps. At 0.05 m/s the jump is not above ``detection_threshold``, no
re-plan fires, and both fail alike (right hip roll at 2.81 s).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from phasewalk.exceptions import ReplanError
from phasewalk.planner import plan, pushed_state, replan
from phasewalk.problem import Problem, ReplanStrategy, load_problem
from phasewalk.sim.result import EventKind
from phasewalk.sim.walk import run_walk
from phasewalk.trajectory import generate


@pytest.fixture(scope="module")
def problem(problems_dir) -> Problem:
    """problems/push_recovery.toml."""
    return load_problem(problems_dir / "push_recovery.toml")


def _with(problem: Problem, strategy: ReplanStrategy) -> Problem:
    return problem.replace(replanning=dataclasses.replace(problem.replanning,
                                                          strategy=strategy))


def test_swing_reach_limits_the_late_replan(problem: Problem) -> None:
    """At x = 0.7 m the KEYFRAME re-plan keeps foot 4 within what the swing can reach in the
    time left; COM_SURFACE (apex velocity kept) cannot and reports it."""
    from phasewalk.model import load_biped

    p = plan(problem)
    nom = generate(p, load_biped(problem.urdf_path()), problem.trajectory)
    t, state = pushed_state(p, problem.push)
    swing = nom.at(t)[0][6:9]
    r = problem.replanning
    res = replan(p, problem.planner, r, t, state, step=3, swing_foot=swing, warm_start=False)
    s3, foot4 = res.plan.steps[0], np.asarray(res.plan.steps[1].foot)
    assert np.linalg.norm(foot4 - swing) <= r.swing_speed_max * (s3.t_end - t) + 1e-7
    surface = dataclasses.replace(r, strategy=ReplanStrategy.COM_SURFACE)
    with pytest.raises(ReplanError):
        replan(p, problem.planner, surface, t, state, step=3, swing_foot=swing,
               warm_start=False)


def test_push_without_replanning_completes(problem: Problem) -> None:
    """Measured, not tuned: without re-planning the enforced walk completes after 0.2 m/s."""
    walk = run_walk(problem, replan_on=False)
    assert walk.result.outcome.completed and not walk.replans


def test_one_detection_per_push(problem: Problem) -> None:
    """The push is detected once (a velocity step is not read again as −J the next tick): the
    infeasible COM_SURFACE re-plan is the only re-planning event, and the walk, keeping its
    plan, completes."""
    walk = run_walk(_with(problem, ReplanStrategy.COM_SURFACE), replan_on=True)
    kinds = [e.kind for e in walk.result.events
             if e.kind in (EventKind.REPLAN, EventKind.REPLAN_FAILED)]
    assert kinds == [EventKind.REPLAN_FAILED] and not walk.replans
    assert walk.result.outcome.completed


def _lateral(problem: Problem, magnitude: float) -> Problem:
    from phasewalk.problem import Push

    return problem.replace(push=Push((0.0, -magnitude, 0.0), at_x=0.7))


def test_lateral_push_survived_only_with_replanning(problem: Problem) -> None:
    """At x = 0.7 m a −0.06 m/s lateral jump fails without re-planning and completes with it."""
    pushed = _lateral(problem, 0.06)
    off = run_walk(pushed, replan_on=False).result
    assert not off.outcome.completed and "joint limit" in off.outcome.reason
    assert off.outcome.steps_taken < len(plan(problem).steps)
    on = run_walk(pushed, replan_on=True)
    assert on.result.outcome.completed and len(on.replans) == 1
    feet = {s.index: s.foot for s in on.replans[0].plan.steps}
    assert feet[4][1] < plan(problem).steps[3].foot[1] - 0.01  # lateral re-search, wider


def test_no_contrast_below_the_detection_threshold(problem: Problem) -> None:
    """At −0.05 m/s (not above detection_threshold) nothing re-plans: both runs end alike."""
    pushed = _lateral(problem, 0.05)
    nominal = plan(problem)
    duration = nominal.steps[4].t_end - nominal.t_start
    off = run_walk(pushed, replan_on=False, duration=duration)
    on = run_walk(pushed, replan_on=True, duration=duration)
    assert not on.replans
    assert off.result.outcome == on.result.outcome and not off.result.outcome.completed
