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

The contrast exists laterally: a +y CoM velocity jump at x = 0.7 m. Measured in 0.01 m/s
steps with issue 13's real feet, the walk fails without re-planning from 0.24 m/s on (0.23
survives) and completes with KEYFRAME and with COM_SURFACE re-planning up to 0.25 m/s (0.26
fails with both): the window is 0.02 m/s wide. The test uses its middle, 0.245 m/s
(``LATERAL_CONTRAST``): without re-planning the right hip roll leaves its range (3.09 s);
with re-planning the lateral footholds are re-searched and the walk completes all 7 steps.

These runs use the default latency model (re-plans take effect 10 ms after detection) and
adoption check (``replanning.adoption = "predicted"``); the lateral contrast runs with both
the paper's supervisor (``adoption = "always"``: the NLP's re-plan) and the default (a
lateral-capture re-plan, issue 21). With a latency longer than the 74 ms
between the detection and the landing of foot 4 the re-plan is dropped and the walk is the
walk without re-planning; with 20 ms the references change at detection + 20 ms and not before.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from phasewalk.planner import plan, pushed_state, solve_replan
from phasewalk.problem import Adoption, Problem, Push, ReplanStrategy, load_problem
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
    res = solve_replan(p, problem.planner, r, t, state, step=3, swing_foot=swing)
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
    # adoption "always": this is the re-plan's own test (with "predicted" the H = 3 re-plan
    # is declined, and the walk completes on the plan in effect)
    r = dataclasses.replace(problem.replanning, strategy=ReplanStrategy.COM_SURFACE,
                            horizon=horizon, adoption=Adoption.ALWAYS)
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
    # (follow-up re-plans of the later steps, sim/supervisor.py FOLLOW_UP_STEPS, are not
    # detections; here the one in step 4 finds no re-plan)
    kinds = [e.kind for e in walk.result.events
             if e.kind in (EventKind.REPLAN, EventKind.REPLAN_FAILED)
             and not e.data.get("follow_up")]
    assert kinds == [EventKind.REPLAN] and len(walk.replans) == 1
    assert walk.result.outcome.completed


def _lateral(problem: Problem, magnitude: float) -> Problem:
    return problem.replace(push=Push((0.0, magnitude, 0.0), at_x=0.7))


LATERAL_CONTRAST = 0.245
"""[m/s] A +y jump at x = 0.7 m in the middle of the window where only re-planning survives,
measured with issue 13's real feet (0.3 kg each, a 0.2 m × 0.12 m sole whose CoP the enforced
QP keeps 10 mm / 5 mm inside its edges, touchdown ≤ 1 m/s, sole-corner clearance): without
re-planning 0.20 and 0.23 survive, 0.24, 0.245 and 0.25 fail (0.245: right hip roll joint
limit at 3.09 s); with KEYFRAME and with COM_SURFACE re-planning 0.24, 0.245 and 0.25
complete and 0.26 fails. The window is narrow; 0.245 sits 0.005 m/s inside both measured
edges rather than on one."""

LATERAL_SURVIVED = 0.20
"""[m/s] A +y jump 0.04 m/s below the first failing one (0.24): survived without re-planning
(measured)."""


@pytest.mark.parametrize("strategy", [ReplanStrategy.KEYFRAME, ReplanStrategy.COM_SURFACE])
def test_lateral_push_survived_only_with_replanning(problem: Problem,
                                                    strategy: ReplanStrategy) -> None:
    """At x = 0.7 m a +0.245 m/s lateral jump fails without re-planning and completes with it
    (the lateral footholds re-searched)."""
    # adoption "always" (the paper's supervisor, the NLP's own lateral feet): with the default
    # adoption check the NLP's re-plan is vetoed (predicted CoM out of reach after 1.57 s with
    # a joint 0.072 rad from its limit) and a lateral-capture candidate is adopted instead
    # (test_lateral_contrast_with_the_default_adoption_adopts_lateral_capture)
    pushed = _with(_lateral(problem, LATERAL_CONTRAST), strategy)
    pushed = pushed.replace(replanning=dataclasses.replace(pushed.replanning,
                                                           adoption=Adoption.ALWAYS))
    off = run_walk(pushed, replan_on=False).result
    assert not off.outcome.completed and off.outcome.reason
    on = run_walk(pushed, replan_on=True)
    assert on.result.outcome.completed and len(on.replans) == 1
    new = {s.index: s.foot for s in on.replans[0].plan.steps}
    old = {s.index: s.foot for s in plan(problem).steps}
    assert max(abs(new[k][1] - old[k][1]) for k in new if k > 3) > 0.01


def test_lateral_contrast_with_the_default_adoption_adopts_lateral_capture(
        problem: Problem) -> None:
    """Issue 21: with the default adoption check the lateral contrast's re-plan has its
    lateral feet re-placed from the pushed lateral state (planner/recapture.py), and the walk
    completes (without re-planning it falls: the test above). Since the candidates on the sole
    (session 6) the one adopted keeps the footholds, re-times the switches and plans step 3
    about the pivot moved 38 mm sideways on the sole; before, it was the keyframe NLP's
    (H = 1) with lateral capture, predicted within reach as long (1.570 s)."""
    pushed = _with(_lateral(problem, LATERAL_CONTRAST), ReplanStrategy.KEYFRAME)
    on = run_walk(pushed, replan_on=True)
    assert on.result.outcome.completed and len(on.replans) == 1
    (event,) = on.result.events_of(EventKind.REPLAN)
    assert ("chosen: footholds kept, switches re-timed + lateral capture (widths ≤ 0.50 m) "
            "on the sole (u = +0, +38 mm)") in event.text
    s3 = next(s for s in on.replans[0].plan.steps if s.index == 3)
    assert s3.cop == pytest.approx((0.0, 0.0385))
    assert event.data["reach_new"] > event.data["reach_keep"] + 0.05


def test_lateral_push_below_the_contrast_is_survived_without_replanning(
        problem: Problem) -> None:
    """Well below the window (0.04 m/s under the first failing jump) the walk survives without
    re-planning."""
    off = run_walk(_lateral(problem, LATERAL_SURVIVED), replan_on=False).result
    assert off.outcome.completed


def test_variant_sets_strategy_and_horizon(problem: Problem) -> None:
    """A scenario variant's strategy and horizon both reach the problem (neither drops the
    other), and NONE turns re-planning off."""
    from phasewalk.sim.scenario import Variant, variant_problem

    v = variant_problem(problem, Variant("x", strategy=ReplanStrategy.COM_SURFACE, horizon=2))
    assert v.replanning.strategy is ReplanStrategy.COM_SURFACE and v.replanning.horizon == 2
    off = variant_problem(problem, Variant("off", strategy=ReplanStrategy.NONE))
    assert not off.simulation.replan and off.replanning == problem.replanning


def _latency(problem: Problem, latency: float) -> Problem:
    return problem.replace(replanning=dataclasses.replace(problem.replanning,
                                                          strategy=ReplanStrategy.KEYFRAME,
                                                          latency=latency))


@pytest.fixture(scope="module")
def unplanned(problem: Problem):
    """The pushed walk without re-planning."""
    return run_walk(problem, replan_on=False)


def test_replan_arriving_after_the_landing_is_dropped(problem: Problem, unplanned) -> None:
    """With a latency (100 ms) longer than the 75 ms left to the landing of foot 4, the
    re-plan would move a foot that is already down: it is dropped with an event, and the walk
    goes on with the plan in effect — tick for tick the walk without re-planning."""
    walk = run_walk(_latency(problem, 0.1), replan_on=True)
    # (the follow-up re-plans of the later steps find none: events, nothing adopted)
    dropped = [e for e in walk.result.events_of(EventKind.REPLAN_FAILED)
               if not e.data.get("follow_up")]
    assert not walk.result.events_of(EventKind.REPLAN) and len(dropped) == 1
    data = dropped[0].data
    assert "dropped" in dropped[0].text and data["planned_time_left"] < 0.1
    assert data["landed"] - data["detected"] < 0.1
    assert len(walk.replans) == 1 and not walk.replans[0].applied
    # The re-plan had moved foot 4 (so dropping it is what kept the foot where it landed).
    # (0.044 m forward, measured with the real feet's sole-clearance rows)
    assert walk.replans[0].plan.steps[1].foot[0] > plan(problem).steps[3].foot[0] + 0.02
    off = unplanned.result
    assert walk.result.outcome.completed and off.outcome.completed
    assert len(walk.result.t) == len(off.t)
    # Equal to round-off (ProxSuite's solves are reproducible to ~1e-15, not bit for bit).
    np.testing.assert_allclose(walk.result.q, off.q, atol=1e-9)
    np.testing.assert_allclose(walk.result.p_ref, off.p_ref, atol=1e-9)


def test_references_change_only_after_the_latency(problem: Problem, unplanned) -> None:
    """With a 20 ms latency the references in effect run until detection + 20 ms (equal to
    the walk without re-planning), then the re-plan's take over (the swing reference moves
    towards the new foot 4) and the walk completes. Every re-plan adopted (``"always"``):
    the judged check declines this one at 20 ms (its references ask the stance foot to pull
    on the ground, a CoM velocity shortfall of 0.45 m/s; it adopts it at the default 10 ms),
    and the hand-over is what is tested here."""
    latency = 0.02
    pr = _latency(problem, latency)
    pr = pr.replace(replanning=dataclasses.replace(pr.replanning, adoption=Adoption.ALWAYS))
    walk = run_walk(pr, replan_on=True)
    (event,) = walk.result.events_of(EventKind.REPLAN)
    rec = walk.replans[0]
    assert rec.applied and rec.latency == latency
    assert event.time == pytest.approx(rec.time + latency, abs=1.01e-3)  # the next tick
    off, on = unplanned.result, walk.result
    before = on.t < event.time
    np.testing.assert_allclose(on.p_ref[before], off.p_ref[: before.sum()], atol=1e-9)
    i = int(np.searchsorted(on.t, event.time))
    assert np.abs(on.p_ref[i + 20, 6] - off.p_ref[i + 20, 6]) > 1e-3
    assert on.outcome.completed


def test_second_detection_after_an_early_landing_replans_step_k(problem: Problem) -> None:
    """Issue 13, item 6: after a first re-plan and an early touchdown of foot 4 (10 ms before
    the planned ζ_3), a second disturbance in step 4 re-plans step 4 from its own reference
    (it used to fail: 'step 4 has stance right in the new plan but left in the nominal').
    States are the Pinocchio model's, from the analytic IK of the tracked references. Every
    re-plan is adopted (the keyframe NLP's): with the adoption check the first re-plan keeps
    the footholds and re-places the lateral feet (issue 21), after which this second push's
    re-plans need foot 5 3 mm beyond the leg's reach."""
    from phasewalk.model import load_biped
    from phasewalk.sim.reference import Retarget, TickState
    from phasewalk.sim.walk import Replanner

    pr = _latency(problem, 0.0)
    pr = pr.replace(replanning=dataclasses.replace(pr.replanning, adoption=Adoption.ALWAYS))
    biped = load_biped(pr.urdf_path())
    p = plan(pr)
    sup = Replanner(pr, biped, p, generate(p, biped, pr.trajectory))
    h = pr.simulation.control_period

    def tick(t: float, step: int, stance, jump: float) -> Retarget | None:
        rp, rdp, _ = sup.nominal.step_reference(step, t)
        foot = next(s.foot for s in sup.plan.steps if s.index == step)
        q, v = biped.solve_inverse_kinematics(stance, rp, rdp, np.asarray(foot))
        v = v.copy()
        v[0] += jump
        return sup(TickState(t, q, v, step, stance))

    s3 = p.steps[2]
    t_push = s3.t_start + 0.5 * s3.duration
    for i in range(3):
        assert tick(t_push + (i - 2) * h, 3, s3.stance, 0.0) is None
    first = tick(t_push + h, 3, s3.stance, 0.3)
    assert isinstance(first, Retarget) and sup.plan.steps[0].index == 3
    zeta3 = sup.plan.steps[0].t_end
    t_land = zeta3 - 0.01  # an early (soft) landing: step 4 while t < ζ_3
    stance4 = s3.stance.other
    for i in range(3):
        assert tick(t_land + i * h, 4, stance4, 0.0) is None
    t2 = t_land + 3 * h
    assert t2 < zeta3
    old_ref = sup.nominal.step_reference(4, t2)
    second = tick(t2, 4, stance4, 0.15)
    assert not sup.events, [e.text for e in sup.events]
    assert isinstance(second, Retarget) and len(sup.replans) == 2
    new = second.plan.steps[0]
    assert new.index == 4 and new.stance is stance4 and new.t_start == pytest.approx(t2)
    # C¹ trunk and swing references at the re-planning time, from step 4's own curves.
    p_new, dp_new, _ = second.reference(new, t2)
    np.testing.assert_allclose(p_new[3:9], old_ref[0][3:9], atol=1e-9)
    np.testing.assert_allclose(dp_new[3:9], old_ref[1][3:9], atol=1e-9)
