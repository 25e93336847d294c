"""A push R admits, re-planned for because the plan in effect is predicted to fail (issue 21).

The push map's +y cell at 69 % of step 3 of ``problems/push_recovery.toml`` (x = 0.658 m, the
CoM moving towards foot 4's side; the push is towards the stance foot), 0.30 m/s: R (the
reduced model's) still holds the pushed state, so the supervisor used to wait; the state left
R only in step 4, where every follow-up re-plan asked the sole for more than it gives, and the
walk fell at the right hip roll (off: the same, the cell's limit without re-planning is
0.27 m/s). The plan in effect, predicted from the measured state at the detection, takes a
joint 0.12 rad past its limit before its CoM leaves the legs' reach: with the supervisor
judging that (``supervisor.doomed``) the re-plan comes at the detection, the footholds kept
with lateral capture on the sole are adopted, and the walk reaches the map's horizon. When the
judged re-plan adopts nothing, the jump is kept for the re-plan at the R exit (seed-1 random
push 18, which that later re-plan saves).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from phasewalk.planner import plan
from phasewalk.problem import Problem, Push, load_problem
from phasewalk.robustness.push_cells import probe_duration, push_phases
from phasewalk.sim import supervisor
from phasewalk.sim.prospects import Prospect
from phasewalk.sim.result import EventKind
from phasewalk.sim.walk import run_walk

PHASE, DY = 5, 0.30


@pytest.fixture(scope="module")
def cell(problems_dir) -> tuple[Problem, float]:
    problem = load_problem(problems_dir / "push_recovery.toml")
    nominal = plan(problem)
    _, x = push_phases(nominal, 3, 8)[PHASE]
    return problem.replace(push=Push((0.0, DY, 0.0), at_x=x)), probe_duration(nominal, 3)


def _walk(cell: tuple[Problem, float], replan: bool):
    pushed, horizon = cell
    pushed = pushed.replace(simulation=dataclasses.replace(pushed.simulation, replan=replan))
    return run_walk(pushed, replan_on=replan, duration=horizon)


def test_doomed_needs_a_joint_past_its_limit_and_a_finite_reach() -> None:
    def p(joint: float, reach: float) -> Prospect:
        return Prospect(joint, 0.01, 10.0, 10.0, 3.0, reach)

    assert supervisor.doomed(p(-0.116, 0.484))
    assert not supervisor.doomed(p(0.05, 0.484))  # close to a limit, not past it
    assert not supervisor.doomed(p(-0.116, np.inf))  # within reach over the whole window


def test_without_replanning_the_walk_falls_at_a_joint_limit(cell) -> None:
    """The reference: the prediction's verdict on the plan in effect, walked."""
    off = _walk(cell, False).result
    assert not off.outcome.completed and "joint limit" in off.outcome.reason


def test_replanned_at_the_detection_the_walk_reaches_the_horizon(cell) -> None:
    walk = _walk(cell, True)
    res = walk.result
    assert res.outcome.completed, res.outcome.reason
    push = res.events_of(EventKind.PUSH)[0].time
    first = walk.replans[0]
    assert first.step == 3 and first.time - push < 0.02  # at the detection, in step 3
    # R held the state at the detection: the trigger was the prediction, not R
    i = int(np.searchsorted(res.t, first.time))
    assert res.bundle[i] != 2


def test_waiting_for_R_the_walk_falls(cell, monkeypatch) -> None:
    """The supervisor before (no judged trigger): re-planned only in step 4, and falls."""
    monkeypatch.setattr(supervisor, "doomed", lambda keep: False)
    walk = _walk(cell, True)
    assert not walk.result.outcome.completed
    assert all(r.step >= 4 for r in walk.replans)


# seed-1 random push 18 of sims/random_pushes.py: (−0.057, +0.280) m/s at t = 1.5342 s, 80 % of
# step 3. The plan in effect is predicted doomed at the detection, inside R; nothing is adopted
# there (every candidate vetoed); the re-plan when the state leaves R later in step 3 saves the
# walk (main's supervisor did the same). Without keeping the jump for it the walk fell.
PUSH_18 = Push((-0.056919279597852486, 0.28036782959614964, 0.0), at_time=1.5341613824815308)


def test_a_declined_judged_replan_leaves_the_r_exit_replan(problems_dir) -> None:
    pushed = load_problem(problems_dir / "push_recovery.toml").replace(push=PUSH_18)
    off = run_walk(pushed, replan_on=False).result
    assert not off.outcome.completed and "hip_roll" in off.outcome.reason
    walk = run_walk(pushed, replan_on=True)
    assert walk.result.outcome.completed, walk.result.outcome.reason
    declined = walk.result.events_of(EventKind.REPLAN_FAILED)
    adopted = walk.result.events_of(EventKind.REPLAN)
    # the judged re-plan at the detection declined, then one adopted later in step 3
    assert declined and declined[0].step == 3 and "declined" in declined[0].text
    assert adopted and adopted[0].step == 3 and adopted[0].time > declined[0].time
