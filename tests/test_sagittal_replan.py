"""Sagittal re-plans on the sole (issue 21, the sagittal half of the push map).

References: scipy's integration of the PIPM about a moved pivot (ẍ = ω² (x − p), Eq. 4), the
divergent-component condition of passing over a pivot, and a walk of the push map that falls
without re-planning and completes with it.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from phasewalk.exceptions import PlanningError
from phasewalk.planner import plan as nominal_plan
from phasewalk.planner.recapture import capture_replan
from phasewalk.planner.sagittal import flowed_switch_replan, time_to_reach
from phasewalk.planner.sole import lateral_retimed_pivot, next_apex_scaled, sagittal_pivot
from phasewalk.problem import Problem, load_problem

W = 4.47  # ≈ √(g / 0.49) [1/s]


def _reach_by_ode(x: float, xd: float, p: float, w: float, target: float) -> tuple[float, float]:
    """First forward crossing of ``target`` by scipy's integration of ẍ = ω² (x − p)."""
    def hit(_t, s):
        return s[0] - target
    hit.terminal, hit.direction = True, 1.0
    sol = solve_ivp(lambda _t, s: [s[1], w * w * (s[0] - p)], (0.0, 5.0), [x, xd],
                    events=hit, rtol=1e-11, atol=1e-12)
    assert sol.t_events[0].size, "the ODE's CoM never reached the target"
    return float(sol.t_events[0][0]), float(sol.y_events[0][0][1])


@pytest.mark.parametrize("x, xd, p", [
    (0.46, 0.32, 0.52),   # behind the pivot, passing it (E > 0)
    (0.735, 0.35, 0.52),  # ahead of the pivot, slow (E < 0): Algorithm 1 cannot start here
    (0.62, -0.09, 0.52),  # pushed back, ahead of the pivot: turns before it
])
def test_time_to_reach_matches_the_integrated_pipm(x: float, xd: float, p: float) -> None:
    tau, v = time_to_reach(x, xd, p, W, 0.753)
    tau_ref, v_ref = _reach_by_ode(x, xd, p, W, 0.753)
    assert tau == pytest.approx(tau_ref, abs=1e-7)
    assert v == pytest.approx(v_ref, abs=1e-7)


def test_time_to_reach_refuses_a_com_that_turns_back_before_the_pivot() -> None:
    # ξ = 0.46 + 0.2/4.47 = 0.505 < p = 0.52: the CoM stops and falls back
    with pytest.raises(PlanningError, match="turns back"):
        time_to_reach(0.46, 0.2, 0.52, W, 0.753)
    sol = solve_ivp(lambda _t, s: [s[1], W * W * (s[0] - 0.52)], (0.0, 2.0), [0.46, 0.2],
                    rtol=1e-10, atol=1e-12)
    assert sol.y[0].max() < 0.52  # the ODE agrees: it never gets there


@pytest.fixture(scope="module")
def problem(problems_dir) -> Problem:
    return load_problem(problems_dir / "push_recovery.toml")


def _pushed(problem: Problem, t: float, dvx: float) -> tuple[object, np.ndarray]:
    pl = nominal_plan(problem)
    p, v, _ = pl.com_at(t)
    return pl, np.r_[p, v[0] + dvx, v[1], v[2]]


def test_sagittal_pivot_toe_forward_heel_backward_none_when_the_com_turns(problem) -> None:
    pl, fwd = _pushed(problem, 1.334, +0.68)
    moved = sagittal_pivot(pl, 3, 1.334, fwd, 0.063, 0.081)
    assert moved is not None and moved[1] == (pytest.approx(0.063), 0.0)  # the toe, clipped
    assert next(s.foot[0] for s in moved[0].steps if s.index == 3) == pytest.approx(0.663)
    pl, back = _pushed(problem, 1.117, -0.43)
    moved = sagittal_pivot(pl, 3, 1.117, back, 0.063, 0.081)
    assert moved is not None and moved[1][0] == pytest.approx(-0.081)
    # a heel reach too short for ξ to stay ahead of the pivot: no plan
    pl, back = _pushed(problem, 1.117, -0.6)
    xi = back[0] + back[3] / pl.steps[2].omega
    assert xi < 0.6 - 0.081
    assert sagittal_pivot(pl, 3, 1.117, back, 0.063, 0.081) is None


def test_a_heel_pivot_lets_algorithm_1_replan_a_backward_push(problem) -> None:
    """From the ankle the CoM does not pass over the stance foot; from the heel it does, and
    its re-plan's step-3 flow is the PIPM about the heel (scipy)."""
    t = 1.117
    pl, back = _pushed(problem, t, -0.43)
    with pytest.raises(PlanningError, match="does not pass over"):
        capture_replan(pl, problem.planner, problem.replanning, t, back, 3)
    shifted, u = sagittal_pivot(pl, 3, t, back, 0.063, 0.081)
    plans, _ = capture_replan(next_apex_scaled(shifted, 3, 1.0, 0.05, 1.5), problem.planner,
                              problem.replanning, t, back, 3)
    s3 = next(s for s in plans[0][1].steps if s.index == 3)
    tau, v = _reach_by_ode(back[0], back[3], 0.6 + u[0], s3.omega, s3.switch_state[0])
    assert s3.t_end - t == pytest.approx(tau, abs=1e-6)
    assert s3.switch_state[3] == pytest.approx(v, abs=1e-6)


def test_flowed_switch_replan_reaches_the_planned_switch_by_the_pivot_flow(problem) -> None:
    """A backward push late in step 3: the CoM is ahead of the ankle but slow, E < 0 about
    the heel (Algorithm 1 refuses); step 3 is flowed to the plan's switch x and step 4 starts
    there, both as scipy integrates them."""
    t = 1.617
    pl, back = _pushed(problem, t, -0.39)
    s3_old, s4_old = pl.steps[2], pl.steps[3]
    u = -0.081
    e = back[3] ** 2 - s3_old.omega**2 * (back[0] - 0.6 - u) ** 2
    assert back[0] > 0.6 + u and e < 0
    new, u1 = flowed_switch_replan(pl, problem.planner, problem.replanning, t, back, 3, u,
                                   0.081)
    s3, s4 = new.steps[0], new.steps[1]
    tau, v = _reach_by_ode(back[0], back[3], 0.6 + u, s3.omega, s3_old.switch_state[0])
    assert s3.t_end - t == pytest.approx(tau, abs=1e-7)
    assert s3.switch_state[0] == pytest.approx(s3_old.switch_state[0], abs=1e-12)
    assert s3.switch_state[3] == pytest.approx(v, abs=1e-7)
    assert s4.start_state[0] == pytest.approx(s3.switch_state[0], abs=1e-9)
    assert s4.start_state[3] == pytest.approx(v, abs=1e-9)
    assert s4.t_start == pytest.approx(s3.t_end, abs=1e-12)
    # step 4 on its pivot (moved back only if the ankle would stop it), its plane kept
    assert -0.081 <= u1 <= 0.0
    assert s4.foot[0] == pytest.approx(s4_old.foot[0] + u1, abs=1e-12)
    assert s4.surface == pytest.approx(s4_old.surface)
    # the plan's own CoM flow (com_at) is the flow about the pivot: scipy at the midpoint
    sol = solve_ivp(lambda _t, s: [s[1], s3.omega**2 * (s[0] - 0.6 - u)], (0.0, tau / 2),
                    [back[0], back[3]], rtol=1e-11, atol=1e-12)
    p_mid, v_mid, _ = new.com_at(t + tau / 2)
    assert p_mid[0] == pytest.approx(sol.y[0, -1], abs=1e-7)
    assert v_mid[0] == pytest.approx(sol.y[1, -1], abs=1e-7)


def test_lateral_retimed_pivot_turns_the_lateral_com_back_in_the_longer_step(problem) -> None:
    """The lateral pivot that brings y to the reference's switch y at the candidate's later
    landing (scipy integrates ÿ = ω² (y − y_p) over the step)."""
    t = 1.117
    pl, back = _pushed(problem, t, -0.43)
    shifted, u = sagittal_pivot(pl, 3, t, back, 0.063, 0.081)
    plans, _ = capture_replan(shifted, problem.planner, problem.replanning, t, back, 3)
    cand = plans[0][1]
    s3 = next(s for s in cand.steps if s.index == 3)
    assert s3.t_end > pl.steps[2].t_end + 0.1  # the heel pivot lengthens step 3
    dy = lateral_retimed_pivot(cand, pl, 3, t, (back[1], back[4]), 0.1)
    y_p = s3.pivot[1] + dy
    sol = solve_ivp(lambda _t, s: [s[1], s3.omega**2 * (s[0] - y_p)], (t, s3.t_end),
                    [back[1], back[4]], rtol=1e-11, atol=1e-13)
    assert sol.y[0, -1] == pytest.approx(pl.steps[2].switch_state[1], abs=1e-6)
    # about the unmoved pivot it ends far sideways (what the re-timing is for)
    sol0 = solve_ivp(lambda _t, s: [s[1], s3.omega**2 * (s[0] - s3.pivot[1])], (t, s3.t_end),
                     [back[1], back[4]], rtol=1e-11, atol=1e-13)
    assert abs(sol0.y[0, -1] - pl.steps[2].switch_state[1]) > 0.05
    assert -0.1 < dy < 0.0 and abs(dy) > 5e-3
    assert lateral_retimed_pivot(cand, pl, 3, t, (back[1], back[4]), 0.005) == -0.005


# ---- a walk of the push map: −x at 6 % of step 3, 0.05 m/s above the limit without re-planning

@pytest.fixture(scope="module")
def backward(problem) -> Problem:
    from phasewalk.problem import Push
    from phasewalk.robustness import push_phases
    _, x = push_phases(nominal_plan(problem), 3, 8)[0]
    return problem.replace(push=Push((-0.46, 0.0, 0.0), at_x=x))


@pytest.mark.slow
def test_a_backward_push_falls_without_replanning_and_walks_with_a_heel_replan(
        backward: Problem, monkeypatch) -> None:
    from phasewalk.sim import candidates
    from phasewalk.sim.result import EventKind
    from phasewalk.sim.walk import run_walk
    off = run_walk(backward, replan_on=False).result
    assert not off.outcome.completed and "knee" in off.outcome.reason
    walk = run_walk(backward, replan_on=True)
    assert walk.result.outcome.completed, walk.result.outcome.reason
    first = walk.replans[0]
    s3 = next(s for s in first.plan.steps if s.index == 3)
    assert -0.0811 <= s3.cop[0] < -0.05  # on the heel, within 0.9 of the enforced sole
    assert "apex velocity" in walk.result.events_of(EventKind.REPLAN)[0].text
    # without the sagittal candidates (session 6's, lateral only) it falls as off does
    monkeypatch.setattr(candidates, "SAGITTAL_COP_FRACTION", (0.0, 0.0))
    lateral_only = run_walk(backward, replan_on=True).result
    assert not lateral_only.outcome.completed


def test_the_sole_vetoes_of_the_adoption_rule_on_measured_prospects() -> None:
    """The numbers of measured adoption decisions (README, *Sagittal re-plans on the sole*):
    a heel re-plan predicted 16.7 m outside the sole against 0.64 m (cop_veto), and one
    scoring −29.6 against −15.2 (sagittal_score_ratio) are vetoed; one scoring −7.4 against
    −15.0 (the −x cell at 81 %, which it saves) is not, nor is a lateral sole candidate."""
    from phasewalk.sim.adoption import AdoptionRule
    from phasewalk.sim.prospects import COP_SCALE, Prospect

    def prospect(cop: float, reach: float = np.inf) -> Prospect:
        return Prospect(0.3, cop, 100.0, 100.0, 3.0, reach, 1.0)

    rule = AdoptionRule()
    keep = prospect(-0.638, reach=0.364)
    far = prospect(-16.664)
    assert "16664 mm outside the sole" in rule.veto(far, far, keep, keep, on_sole=True)
    assert rule.veto(far, far, keep, keep, on_sole=False) is None
    keep = prospect(-15.2 * COP_SCALE, reach=0.327)
    worse = prospect(-29.6 * COP_SCALE, reach=0.924)
    assert worse.score == pytest.approx(-29.6)
    assert "below 1.5 times" in rule.veto(worse, worse, keep, keep, on_sole=True,
                                          sagittal=True)
    assert rule.veto(worse, worse, keep, keep, on_sole=True) is None  # a lateral candidate
    better = prospect(-7.4 * COP_SCALE, reach=1.275)
    keep = prospect(-15.0 * COP_SCALE, reach=0.417)
    assert rule.veto(better, better, keep, keep, on_sole=True, sagittal=True) is None
    assert rule.adopt(better, keep)
    # a plan in effect with a positive score: a sagittal candidate scoring above −1.5 passes
    ok = prospect(-1.4 * COP_SCALE)
    assert rule.veto(ok, ok, prospect(0.01, reach=0.4), prospect(0.01), on_sole=True,
                     sagittal=True) is None


def test_a_lower_next_apex_velocity_brings_the_switch_back(problem) -> None:
    """Footholds kept on the heel, step 4's apex velocity scaled: the switch is the crossing of
    step 3's curve through the state, ẋ² = E + ω² (x − p)², with step 4's,
    ẋ² = v² + ω'² (x − x_4)² (root found by scipy), and a lower v moves it back."""
    from scipy.optimize import brentq
    t = 1.117
    pl, back = _pushed(problem, t, -0.43)
    shifted, u = sagittal_pivot(pl, 3, t, back, 0.063, 0.081)
    p = 0.6 + u[0]
    switches = []
    for scale in (1.0, 0.3):
        plans, _ = capture_replan(next_apex_scaled(shifted, 3, scale, 0.05, 1.5),
                                  problem.planner, problem.replanning, t, back, 3)
        new = plans[0][1]
        s3, s4 = (next(s for s in new.steps if s.index == k) for k in (3, 4))
        assert s4.apex_velocity == pytest.approx(scale * pl.steps[3].apex_velocity, rel=1e-9)
        e = back[3] ** 2 - s3.omega**2 * (back[0] - p) ** 2
        x4 = s4.foot[0]
        root = brentq(lambda x: e + s3.omega**2 * (x - p) ** 2 - s4.apex_velocity**2
                      - s4.omega**2 * (x - x4) ** 2, p, x4)
        assert s3.switch_state[0] == pytest.approx(root, abs=1e-6)
        switches.append(s3.switch_state[0])
    assert switches[1] < switches[0] - 0.005
