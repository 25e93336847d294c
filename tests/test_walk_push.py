"""The Section 7.3 push under the ``enforced`` contact model: what the measurements support.

Measured (x = 0.7 m, H = 1, hip references = planned CoM − the robot's CoM offset, landing
slope ≤ 2): the push lands 86 % through step 3, 75 ms before ζ_3, with the swing ankle
0.21 m from foot 4.

Sagittal +0.2 m/s: without re-planning the walk completes (bisected to 0.01 m/s it survives
0.79 m/s and fails at 0.80 m/s: right hip roll limit at 3.51 s); with KEYFRAME re-planning
(foot 4 moves 0.12 m forward and lands 34 ms later) it completes; with COM_SURFACE re-planning
over the problem's one-step horizon (footholds kept, ω_4 4.704 → 4.689 1/s, less steep as in
Fig. 6, the apex velocity 0.40 → 0.78 m/s, step 4 shortened to 0.29 s) it falls (left knee
limit at 1.90 s; under Assumption 2 the same re-plan completes); over two steps (ω_4 → 5.0,
the surface of step 4 descending at a = −0.40, ω_5 4.34 → 4.55, apex velocities 0.73 and
0.45 m/s) it completes, and so over three. The KEYFRAME re-plan fails from 0.3 m/s on (0.3: the new
pre-impact pose of foot 4 is out of reach; 0.4: the NLP does not converge) and the walk keeps
its plan, so no sagittal magnitude is survived only with re-planning.

The contrast exists laterally: a +y CoM velocity jump at x = 0.7 m. Bisected to 0.01 m/s, the
smallest magnitude that the walk survives with re-planning and fails without is 0.24 m/s
(``LATERAL_CONTRAST``): without re-planning the right hip roll leaves its range (3.37 s);
with KEYFRAME and with COM_SURFACE re-planning the lateral footholds are re-searched and the
walk completes all 7 steps. At 0.23 m/s the walk survives without re-planning.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from phasewalk.planner import plan, pushed_state, replan
from phasewalk.problem import Problem, Push, ReplanStrategy, load_problem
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


def _replan_at_push(problem: Problem, strategy: ReplanStrategy):
    from phasewalk.model import load_biped

    p = plan(problem)
    nom = generate(p, load_biped(problem.urdf_path()), problem.trajectory)
    t, state = pushed_state(p, problem.push)
    swing = nom.at(t)[0][6:9]
    r = dataclasses.replace(problem.replanning, strategy=strategy)
    res = replan(p, problem.planner, r, t, state, step=3, swing_foot=swing, warm_start=False)
    return p, t, swing, res


def test_swing_reach_limits_the_late_replan(problem: Problem) -> None:
    """At x = 0.7 m the KEYFRAME re-plan keeps foot 4 within what the swing can reach in the
    time left, and moves it forward (the push added energy)."""
    p, t, swing, res = _replan_at_push(problem, ReplanStrategy.KEYFRAME)
    s3, foot4 = res.plan.steps[0], np.asarray(res.plan.steps[1].foot)
    assert np.linalg.norm(foot4 - swing) <= problem.replanning.swing_speed_max * (s3.t_end - t) \
        + 1e-7
    # Measured: +0.045 m (reach-bound: the nominal swing ankle is 0.19 m from the new foot 4,
    # all it can travel in the time left). It was +0.12 m (bound > 0.05) before the sole-corner
    # clearance and the 1 m/s touchdown bound reshaped the swing: at the push the ankle is now
    # at x = 0.768 m, z = 0.213 m (was 0.720 m, 0.246 m).
    assert foot4[0] > p.steps[3].foot[0] + 0.04


def test_com_surface_replan_keeps_footholds_and_flattens_omega(problem: Problem) -> None:
    """COM_SURFACE keeps the sagittal footholds and re-designs step 4's surface: ω_4 less
    steep than the nominal's (Fig. 6), the apex velocity following the added energy."""
    p, _, _, res = _replan_at_push(problem, ReplanStrategy.COM_SURFACE)
    new4, old4 = res.plan.steps[1], p.steps[3]
    assert new4.foot[0] == pytest.approx(old4.foot[0], abs=1e-12)
    assert new4.omega < old4.omega
    assert new4.apex_velocity > old4.apex_velocity + 0.1


def test_push_without_replanning_completes(problem: Problem) -> None:
    """Measured, not tuned: without re-planning the enforced walk completes after 0.2 m/s."""
    walk = run_walk(problem, replan_on=False)
    assert walk.result.outcome.completed and not walk.replans


@pytest.mark.parametrize("horizon", [2, 3])
def test_com_surface_replanning_over_two_steps_completes_after_the_push(
        problem: Problem, horizon: int) -> None:
    """COM_SURFACE over a 2- or 3-step horizon re-designs the surfaces of steps 4 and 5 (and 6),
    keeps every sagittal foothold, and the enforced walk completes after the +0.2 m/s push."""
    r = dataclasses.replace(problem.replanning, strategy=ReplanStrategy.COM_SURFACE,
                            horizon=horizon)
    walk = run_walk(problem.replace(replanning=r), replan_on=True)
    assert walk.result.outcome.completed and len(walk.replans) == 1
    new = walk.replans[0].plan.steps
    old = {s.index: s for s in plan(problem).steps}
    assert all(s.foot[0] == pytest.approx(old[s.index].foot[0], abs=1e-12) for s in new)
    assert any(abs(s.omega - old[s.index].omega) > 0.1 for s in new)


def test_keyframe_replanning_completes_after_the_push(problem: Problem) -> None:
    """With KEYFRAME re-planning the enforced walk completes after the +0.2 m/s push; the push
    is detected once (a velocity step is not read again as −J the next tick) and re-plans
    once."""
    walk = run_walk(_with(problem, ReplanStrategy.KEYFRAME), replan_on=True)
    kinds = [e.kind for e in walk.result.events
             if e.kind in (EventKind.REPLAN, EventKind.REPLAN_FAILED)]
    assert kinds == [EventKind.REPLAN] and len(walk.replans) == 1
    assert walk.result.outcome.completed


def _lateral(problem: Problem, magnitude: float) -> Problem:
    return problem.replace(push=Push((0.0, magnitude, 0.0), at_x=0.7))


LATERAL_CONTRAST = 0.24
"""[m/s] The smallest +y jump at x = 0.7 m (bisected to 0.01 m/s) survived only with
re-planning. Re-measured with issue 13's real feet (0.3 kg each, a 0.2 m × 0.12 m sole whose
CoP the enforced QP keeps 10 mm / 5 mm inside its edges, touchdown ≤ 1 m/s, sole-corner
clearance): 0.18–0.23 m/s survived without re-planning, 0.24 fails (right hip roll joint limit
at 3.37 s) and completes with it — the value of the massless 0.1 m-wide foot, by
coincidence."""


@pytest.mark.parametrize("strategy", [ReplanStrategy.KEYFRAME, ReplanStrategy.COM_SURFACE])
def test_lateral_push_survived_only_with_replanning(problem: Problem,
                                                    strategy: ReplanStrategy) -> None:
    """At x = 0.7 m a +0.24 m/s lateral jump fails without re-planning and completes with it
    (the lateral footholds re-searched)."""
    pushed = _with(_lateral(problem, LATERAL_CONTRAST), strategy)
    off = run_walk(pushed, replan_on=False).result
    assert not off.outcome.completed and off.outcome.reason
    on = run_walk(pushed, replan_on=True)
    assert on.result.outcome.completed and len(on.replans) == 1
    new = {s.index: s.foot for s in on.replans[0].plan.steps}
    old = {s.index: s.foot for s in plan(problem).steps}
    assert max(abs(new[k][1] - old[k][1]) for k in new if k > 3) > 0.01


def test_lateral_push_below_the_contrast_is_survived_without_replanning(
        problem: Problem) -> None:
    """The bisection's other end: 0.01 m/s less, the walk survives without re-planning."""
    off = run_walk(_lateral(problem, LATERAL_CONTRAST - 0.01), replan_on=False).result
    assert off.outcome.completed


def test_variant_sets_strategy_and_horizon(problem: Problem) -> None:
    """A scenario variant's strategy and horizon both reach the problem (neither drops the
    other), and NONE turns re-planning off."""
    from phasewalk.sim.scenario import Variant, variant_problem

    v = variant_problem(problem, Variant("x", strategy=ReplanStrategy.COM_SURFACE, horizon=2))
    assert v.replanning.strategy is ReplanStrategy.COM_SURFACE and v.replanning.horizon == 2
    off = variant_problem(problem, Variant("off", strategy=ReplanStrategy.NONE))
    assert not off.simulation.replan and off.replanning == problem.replanning
