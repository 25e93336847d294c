"""The flowed heel step on a part of the heel shift (issue 21, session 8).

The push map's −x cell at 69 % of step 3 of ``problems/push_recovery.toml`` (x = 0.658 m),
−0.48 m/s: the walk's limit without re-planning is 0.47 m/s (at 0.48 the left knee leaves its
range). The flowed candidate on the whole heel shift (81 mm, step 3 flowed to the switch) is
vetoed: its prediction takes a joint within 0.035 rad of its limit. Flowed on 0.7 of that shift
(57 mm) it keeps the joints 0.14 rad away, is adopted, and the walk reaches the map's horizon.
"""

from __future__ import annotations

import dataclasses

import pytest

from phasewalk.planner import plan
from phasewalk.problem import Problem, Push, load_problem
from phasewalk.robustness.push_cells import probe_duration, push_phases
from phasewalk.sim import candidates
from phasewalk.sim.result import EventKind
from phasewalk.sim.walk import run_walk

PHASE, DX = 5, -0.48


@pytest.fixture(scope="module")
def cell(problems_dir) -> tuple[Problem, float]:
    """The push map's −x cell at 69 % of step 3, −0.48 m/s, and the map's horizon [s]."""
    problem = load_problem(problems_dir / "push_recovery.toml")
    nominal = plan(problem)
    _, x = push_phases(nominal, 3, 8)[PHASE]
    return problem.replace(push=Push((DX, 0.0, 0.0), at_x=x)), probe_duration(nominal, 3)


def _walk(cell: tuple[Problem, float], replan: bool):
    pushed, horizon = cell
    pushed = pushed.replace(simulation=dataclasses.replace(pushed.simulation, replan=replan))
    return run_walk(pushed, replan_on=replan, duration=horizon)


def test_without_replanning_the_knee_leaves_its_range(cell) -> None:
    """The reference: at −0.48 m/s, 0.01 m/s above the cell's off limit, the left knee
    leaves its range."""
    off = _walk(cell, False).result
    assert not off.outcome.completed and "knee" in off.outcome.reason


def test_on_the_whole_heel_shift_alone_the_flowed_step_is_vetoed(cell, monkeypatch) -> None:
    """Main's candidates (the flowed step on the whole shift only): vetoed for a joint near
    its limit, nothing adopted, and the walk falls."""
    monkeypatch.setattr(candidates, "FLOWED_HEEL_FRACTIONS", (1.0,))
    walk = _walk(cell, True)
    assert not walk.result.outcome.completed
    declined = walk.result.events_of(EventKind.REPLAN_FAILED)[0].text
    assert "flowed to the switch" in declined and "of its limit" in declined


def test_flowed_on_part_of_the_heel_the_walk_reaches_the_horizon(cell, monkeypatch) -> None:
    """The default fractions: the flowed step on 0.7 of the whole heel shift is adopted (its
    planned centre of pressure 0.7 of the shift sagittal_pivot gives at the re-plan, the heel
    reach of the sole, 81 mm, here), and the walk reaches the horizon. The state left R at the
    detection: the plan in effect is not judged (``Walk.judges`` empty)."""
    shifts: dict[float, float] = {}  # re-plan time [s] -> the whole heel shift [m]
    real = candidates.sagittal_pivot

    def recorded(plan, step, t, start, toe, heel):
        out = real(plan, step, t, start, toe, heel)
        if toe == 0.0 and out is not None:  # the heel-only call the flowed steps are built on
            shifts[float(t)] = out[1][0]
        return out

    monkeypatch.setattr(candidates, "sagittal_pivot", recorded)
    walk = _walk(cell, True)
    assert walk.result.outcome.completed, walk.result.outcome.reason
    first = walk.replans[0]
    s3 = next(s for s in first.plan.steps if s.index == 3)
    half = 0.5 * walk.biped.foot.length - walk.problem.control.cop_margin[0]
    heel = candidates.SAGITTAL_COP_FRACTION[1] * half
    whole = shifts[first.time]
    assert whole == pytest.approx(-heel, abs=1e-12)  # toward the heel, as far as it reaches
    # 0.7 of it (measured: equal to the last bit, 0.0567 m; 1e-12 m allows the rounding of
    # a differently ordered product)
    assert s3.cop[0] == pytest.approx(0.7 * whole, abs=1e-12)
    assert "flowed to the switch" in walk.result.events_of(EventKind.REPLAN)[0].text
    assert walk.judges == ()  # the state left R at the detection: re-planned, not judged
