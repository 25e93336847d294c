"""Tests of Algorithm 1 and the keyframe map Φ (planner/keyframes.py)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from phasewalk.exceptions import PhasewalkError
from phasewalk.planner import Keyframes, Plan, keyframe_map, orbital_energy, plan, plan_from_state
from phasewalk.problem import Problem, Stance, Step


def _energy(x: float, xd: float, w: float, xf: float) -> float:
    return float(orbital_energy()(x, xd, w, xf))


def test_switch_states_lie_on_both_curves(any_plan: Plan) -> None:
    """Each sagittal switch state lies on the phase curves of both adjacent steps (1e-10)."""
    nxt = [*any_plan.steps[1:], None]
    for s, s2 in zip(any_plan.steps, nxt, strict=True):
        x, xd = s.switch_state[0], s.switch_state[3]
        assert _energy(x, xd, s.omega, s.foot[0]) == pytest.approx(0.5 * s.apex_velocity**2,
                                                                    abs=1e-10)
        w2, f2, v2 = ((s2.omega, s2.foot[0], s2.apex_velocity) if s2 else
                      (any_plan.next_omega, any_plan.next_foot[0], any_plan.next_apex_velocity))
        assert _energy(x, xd, w2, f2) == pytest.approx(0.5 * v2**2, abs=1e-10)
        assert s.foot[0] < x < f2


def test_lateral_synchronization(any_plan: Plan) -> None:
    """At every ζ_k the lateral CoM is on the walking line and on both lateral curves (1e-10)."""
    steps = any_plan.steps
    for s in steps:
        assert s.switch_state[1] == pytest.approx(any_plan.y_line, abs=1e-10)
    for s, s2 in zip(steps[:-1], steps[1:], strict=True):
        y, yd = s.switch_state[1], s.switch_state[4]
        e1 = _energy(s.start_state[1], s.start_state[4], s.omega, s.foot[1])
        e2 = _energy(s2.switch_state[1], s2.switch_state[4], s2.omega, s2.foot[1])
        assert _energy(y, yd, s.omega, s.foot[1]) == pytest.approx(e1, abs=1e-10)
        assert _energy(y, yd, s2.omega, s2.foot[1]) == pytest.approx(e2, abs=1e-10)


def test_feet_alternate_and_within_reach(any_plan: Plan) -> None:
    """Stances alternate from the first stance and feet stay within 0.2 m of the hips laterally."""
    for s in any_plan.steps:
        side = 1.0 if s.stance is Stance.LEFT else -1.0
        assert side * (s.foot[1] - any_plan.y_line) > 0
        hip_y = np.array([s.start_state[1], s.switch_state[1]]) + side * 0.1
        assert np.all(np.abs(s.foot[1] - hip_y) < 0.2)
    stances = [s.stance for s in any_plan.steps] + [any_plan.next_stance]
    assert all(a.other is b for a, b in zip(stances[:-1], stances[1:], strict=True))


def test_continuity_and_z_jump(any_plan: Plan) -> None:
    """p_CoM, ẋ, ẏ are continuous at each ζ_k and ż jumps by the slope change (1e-10)."""
    for s, s2 in zip(any_plan.steps[:-1], any_plan.steps[1:], strict=True):
        pre, post = np.array(s.switch_state), np.array(s2.start_state)
        assert np.max(np.abs(pre[[0, 1, 2, 3, 4]] - post[[0, 1, 2, 3, 4]])) < 1e-10
        da, db = s2.surface[0] - s.surface[0], s2.surface[1] - s.surface[1]
        assert post[5] - pre[5] == pytest.approx(da * pre[3] + db * pre[4], abs=1e-10)
        eps = 1e-7
        p_m, v_m, _ = any_plan.com_at(s.t_end - eps)
        p_p, v_p, _ = any_plan.com_at(s.t_end)
        assert np.max(np.abs(p_m - p_p)) < 1e-6 and np.max(np.abs(v_m[:2] - v_p[:2])) < 1e-5
        assert np.max(np.abs(p_p - post[:3])) < 1e-12


def test_com_function_matches_ode_integration(uneven_problem: Problem) -> None:
    """Plan.com equals solve_ivp (DOP853) of Eq. 4 over every whole step of the plan (1e-8)."""
    pl = plan(uneven_problem)
    for s in pl.steps:
        state = np.array(s.start_state)[[0, 1, 3, 4]]
        fx, fy = s.foot[0], s.foot[1]
        w2 = s.omega**2
        sol = solve_ivp(lambda _t, q, fx=fx, fy=fy, w2=w2: [q[2], q[3], w2 * (q[0] - fx),
                                                            w2 * (q[1] - fy)],
                        (s.t_start, s.t_end), state, method="DOP853", rtol=1e-13, atol=1e-13,
                        dense_output=True)
        for t in np.linspace(s.t_start, s.t_end, 7)[:-1]:
            p, v, _ = pl.com_at(float(t))
            ref = sol.sol(t)
            assert np.max(np.abs(np.r_[p[:2], v[:2]] - ref)) < 1e-8
            assert p[2] == pytest.approx(np.dot(s.surface, [p[0], p[1], 1.0]), abs=1e-12)
        end = np.array(s.switch_state)[[0, 1, 3, 4]]
        assert np.max(np.abs(sol.y[:, -1] - end)) < 1e-8


def test_keyframe_map_reproduces_plan(any_plan: Plan) -> None:
    """Φ applied keyframe by keyframe reproduces the switch states and step durations (1e-10)."""
    phi = keyframe_map()
    steps = any_plan.steps
    omegas = [s.omega for s in steps] + [any_plan.next_omega]
    feet = [s.foot[0] for s in steps] + [any_plan.next_foot[0]]
    apex = [s.apex_velocity for s in steps] + [any_plan.next_apex_velocity]
    v, prev = apex[0], None
    for k, s in enumerate(steps):
        out = [float(o) for o in phi(v, feet[k], omegas[k], omegas[k + 1], feet[k + 1],
                                     apex[k + 1])]
        v_next, x_next, xs, xds, ts, dur, ok = out
        assert ok == 1.0 and x_next == feet[k + 1]
        assert xs == pytest.approx(s.switch_state[0], abs=1e-10)
        assert xds == pytest.approx(s.switch_state[3], abs=1e-10)
        if prev is not None:
            assert s.duration == pytest.approx(prev[1] - prev[0] + ts, abs=1e-12)
        prev, v = (ts, dur), v_next
        assert v == pytest.approx(apex[k + 1], abs=1e-12)


def test_plan_records(any_plan: Plan) -> None:
    """Step records chain ζ_{k-1} → ζ_k from 0, and step_at picks the step holding t."""
    assert any_plan.steps[0].t_start == 0.0
    for k, s in enumerate(any_plan.steps, start=1):
        assert s.index == k and s.t_end > s.t_start
        assert any_plan.step_at(0.5 * (s.t_start + s.t_end)) is s
    assert any_plan.duration == pytest.approx(any_plan.steps[-1].t_end)


def test_replan_from_own_state_reproduces_plan(uneven_problem: Problem) -> None:
    """Re-planning from the nominal state mid-step reproduces the remaining nominal plan (1e-9)."""
    nominal = plan(uneven_problem)
    s = nominal.steps[2]
    t = 0.5 * (s.t_start + s.t_end)
    p, v, _ = nominal.com_at(t)
    kf = nominal.keyframes
    sub = Keyframes(*(getattr(kf, f.name)[2:] for f in dataclasses.fields(kf)))
    sub = dataclasses.replace(sub, surfaces=(s.surface,) + (None,) * (len(sub.foot_x) - 1))
    re = plan_from_state(uneven_problem.planner, sub, np.r_[p, v], t, first_index=3,
                         first_stance=s.stance, first_foot_y=s.foot[1])
    assert isinstance(re, Plan) and re.steps[0].index == 3 and re.t_start == t
    for a, b in zip(re.steps, nominal.steps[2:], strict=True):
        assert a.t_end == pytest.approx(b.t_end, abs=1e-9)
        assert np.allclose(a.switch_state, b.switch_state, atol=1e-9)
        assert np.allclose(a.foot, b.foot, atol=1e-9)


def test_replan_after_push_is_a_plan(uneven_problem: Problem) -> None:
    """A +0.2 m/s push mid-step gives a valid re-plan whose CoM starts at the pushed state."""
    nominal = plan(uneven_problem)
    s = nominal.steps[1]
    t = s.t_start + 0.4 * s.duration
    p, v, _ = nominal.com_at(t)
    kf = nominal.keyframes
    sub = Keyframes(*(getattr(kf, f.name)[1:] for f in dataclasses.fields(kf)))
    sub = dataclasses.replace(sub, surfaces=(s.surface,) + (None,) * (len(sub.foot_x) - 1))
    re = plan_from_state(uneven_problem.planner, sub, np.r_[p, v + [0.2, 0, 0]], t,
                         first_index=2, first_stance=s.stance, first_foot_y=s.foot[1])
    p0, v0, _ = re.com_at(t)
    assert np.allclose(p0, p, atol=1e-12) and v0[0] == pytest.approx(v[0] + 0.2, abs=1e-12)
    assert re.steps[0].apex_velocity > s.apex_velocity


def test_no_switch_raises_naming_step(flat_problem: Problem) -> None:
    """Curves that do not cross between the feet raise a PlanningError naming the step."""
    steps = list(flat_problem.steps)
    steps[3] = dataclasses.replace(steps[3], apex_velocity=2.5)
    with pytest.raises(PhasewalkError, match=r"step 3: .*does not cross"):
        plan(flat_problem.replace(steps=tuple(steps)))


def test_surfaces_not_meeting_raise(flat_problem: Problem) -> None:
    """Explicit surfaces that do not meet at a switch raise a PlanningError naming both steps."""
    steps = [dataclasses.replace(s, surface=(0.0, 0.0, 0.64)) for s in flat_problem.steps]
    steps[2] = dataclasses.replace(steps[2], surface=(0.0, 0.0, 0.70))
    with pytest.raises(PhasewalkError, match=r"steps 2 and 3: CoM surfaces do not meet"):
        plan(flat_problem.replace(steps=tuple(steps)))


def test_explicit_level_surfaces_match_constructed(flat_problem: Problem) -> None:
    """Explicit level surfaces at the CoM height give the same plan as constructed ones."""
    steps = tuple(dataclasses.replace(s, surface=(0.0, 0.0, s.com_height))
                  for s in flat_problem.steps)
    a, b = plan(flat_problem), plan(flat_problem.replace(steps=steps))
    assert np.allclose(a.landing_instants, b.landing_instants, atol=1e-12)


def test_surface_below_foot_raises() -> None:
    """A CoM surface below its foot is a PlanningError naming the step."""
    steps = (Step(foot_x=0.0, com_height=0.64), Step(foot_x=0.3, com_height=0.64,
                                                     surface=(0.0, 0.0, -0.1)))
    with pytest.raises(PhasewalkError, match=r"step 2: .*not above the foot"):
        plan(Problem(steps=steps))
