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
push 18, which that later re-plan saves). The judged prediction is on the re-planning path,
recorded per jump (``Walk.judges``) and not in the supervisor's per-tick time.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from phasewalk.planner import plan
from phasewalk.planner.automaton import Region
from phasewalk.problem import Problem, Push, load_problem
from phasewalk.robustness.push_cells import probe_duration, push_phases
from phasewalk.sim import supervisor
from phasewalk.sim.prospects import Prospect
from phasewalk.sim.result import EventKind
from phasewalk.sim.summary import summarize
from phasewalk.sim.walk import run_walk

PHASE, DY = 5, 0.30


@pytest.fixture(scope="module")
def cell(problems_dir) -> tuple[Problem, float]:
    """The push map's +y cell at 69 % of step 3, 0.30 m/s, and the map's horizon [s]."""
    problem = load_problem(problems_dir / "push_recovery.toml")
    nominal = plan(problem)
    _, x = push_phases(nominal, 3, 8)[PHASE]
    return problem.replace(push=Push((0.0, DY, 0.0), at_x=x)), probe_duration(nominal, 3)


def _walk(cell: tuple[Problem, float], replan: bool):
    pushed, horizon = cell
    pushed = pushed.replace(simulation=dataclasses.replace(pushed.simulation, replan=replan))
    return run_walk(pushed, replan_on=replan, duration=horizon)


def test_doomed_needs_a_joint_past_its_limit_and_a_finite_reach() -> None:
    """Doomed: a joint past its limit (margin < 0) and the CoM leaving reach in the window
    (the cell's numbers at its detection: −0.116 rad, 0.484 s); either alone is not."""
    def p(joint: float, reach: float) -> Prospect:
        return Prospect(joint, 0.01, 10.0, 10.0, 3.0, reach)

    assert supervisor.doomed(p(-0.116, 0.484))
    assert not supervisor.doomed(p(0.05, 0.484))  # close to a limit, not past it
    assert not supervisor.doomed(p(-0.116, np.inf))  # within reach over the whole window


def test_without_replanning_the_walk_falls_at_a_joint_limit(cell) -> None:
    """The reference: the prediction's verdict on the plan in effect, walked (re-planning
    off: nothing judged)."""
    walk = _walk(cell, False)
    off = walk.result
    assert not off.outcome.completed and "joint limit" in off.outcome.reason
    assert walk.judges == ()


def test_replanned_at_the_detection_the_walk_reaches_the_horizon(cell) -> None:
    """Judged doomed at the detection while R holds the state: the re-plan comes in step 3 at
    once (its record's time is the judge's, the prediction part of its ``wall_first``) and
    the walk completes."""
    walk = _walk(cell, True)
    res = walk.result
    assert res.outcome.completed, res.outcome.reason
    push = res.events_of(EventKind.PUSH)[0].time
    first = walk.replans[0]
    assert first.step == 3 and first.time - push < 0.02  # at the detection, in step 3
    # R held the state at the detection: the trigger was the prediction, not R
    i = int(np.searchsorted(res.t, first.time))
    assert res.bundle[i] != Region.OUTSIDE.value
    (judge,) = walk.judges  # one jump, judged once
    assert judge.doomed and judge.step == 3 and judge.time == first.time
    assert 0.0 < judge.wall < first.wall_first and judge.cpu > 0.0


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
    """Seed-1 random push 18: off falls at the hip roll; judged doomed at the detection,
    every candidate declined, the jump kept; the re-plan at the R exit later in step 3 (not
    judged again) is adopted and the walk completes."""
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
    (judge,) = walk.judges
    assert judge.doomed and judge.time == pytest.approx(declined[0].time, abs=1e-9)


SLEEP = 0.1  # [s] added to the judged prediction: far above any tick's own time (~0.1 ms)


def test_a_judged_prediction_is_recorded_and_not_in_the_tick_times(cell, monkeypatch) -> None:
    """A jump inside R judged not doomed (``doomed`` False, the prediction made 0.1 s longer):
    one record of the prediction's time at the detection; no tick's supervisor time holds
    it (it is the re-planning path's); the summary states it."""
    import time

    real = supervisor.predict

    def slow(*args, **kwargs):
        time.sleep(SLEEP)
        return real(*args, **kwargs)

    monkeypatch.setattr(supervisor, "predict", slow)
    monkeypatch.setattr(supervisor, "doomed", lambda keep: False)
    walk = _walk(cell, True)
    push = walk.result.events_of(EventKind.PUSH)[0].time
    (judge,) = walk.judges
    assert not judge.doomed and judge.step == 3 and 0.0 <= judge.time - push < 0.02
    assert judge.wall >= SLEEP and 0.0 < judge.cpu < SLEEP
    assert walk.supervisor_time.max() < 0.5 * SLEEP
    s = summarize(walk, stability=False)
    assert s.judge_events == ((judge.time, 3, judge.wall, judge.cpu, False),)
    assert f"judged {judge.time:.4f} s in step 3" in s.table()
