"""Tests of Algorithm 1 and the keyframe map Φ (planner/keyframes.py)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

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


def _apex_flow(x_foot: float, v: float, w: float, x_end: float, backward: bool):
    """scipy (DOP853): the torque-free PIPM ẍ = ω²(x − x_foot) from the apex (x_foot, v),
    forward or backward in time, until x reaches x_end."""

    def hit(_t, z):
        return z[0] - x_end

    hit.terminal = True
    span = (0.0, -5.0) if backward else (0.0, 5.0)
    return solve_ivp(lambda _t, z: [z[1], w**2 * (z[0] - x_foot)], span, [x_foot, v],
                     events=hit, method="DOP853", rtol=1e-13, atol=1e-13, dense_output=True)


def test_keyframe_map_matches_integrated_phase_curves(any_plan: Plan) -> None:
    """Φ against scipy: the forward flow from apex k and the backward flow from apex k+1 cross
    at Φ's switch state (1e-8), reached Φ's t_switch after apex k, Φ's duration before apex
    k+1, and the plan's steps last from crossing to crossing (1e-8 s)."""
    phi = keyframe_map()
    steps = any_plan.steps
    omegas = [s.omega for s in steps] + [any_plan.next_omega]
    feet = [s.foot[0] for s in steps] + [any_plan.next_foot[0]]
    apex = [s.apex_velocity for s in steps] + [any_plan.next_apex_velocity]
    tail = None  # time from switch k−1 to apex k, along the integrated curve
    for k in range(len(steps)):
        out = [float(o) for o in phi(apex[k], feet[k], omegas[k], omegas[k + 1], feet[k + 1],
                                     apex[k + 1])]
        v_next, _, xs, xds, ts, dur, ok = out
        fwd = _apex_flow(feet[k], apex[k], omegas[k], feet[k + 1], backward=False)
        bwd = _apex_flow(feet[k + 1], apex[k + 1], omegas[k + 1], feet[k], backward=True)

        def t_back(x: float, bwd=bwd) -> float:
            return brentq(lambda t: bwd.sol(t)[0] - x, bwd.t_events[0][0], 0.0, xtol=1e-15)

        def gap(t: float, fwd=fwd, t_back=t_back, bwd=bwd) -> float:
            x, xd = fwd.sol(t)
            return xd - bwd.sol(t_back(x))[1]

        t_cross = brentq(gap, 1e-9, fwd.t_events[0][0] - 1e-9, xtol=1e-15)
        x_cross, xd_cross = fwd.sol(t_cross)
        assert ok == 1.0 and v_next == pytest.approx(apex[k + 1], abs=1e-10)
        assert xs == pytest.approx(x_cross, abs=1e-8) and xds == pytest.approx(xd_cross, abs=1e-8)
        assert ts == pytest.approx(t_cross, abs=1e-8)
        assert dur == pytest.approx(t_cross - t_back(x_cross), abs=1e-8)
        assert xs == pytest.approx(steps[k].switch_state[0], abs=1e-8)
        if tail is not None:  # the plan's step k lasts from switch k−1 to switch k
            assert steps[k].duration == pytest.approx(tail + t_cross, abs=1e-8)
        tail = -t_back(x_cross)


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
