"""Lateral capture (planner/recapture.py) against an independent integration of the PIPM."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from phasewalk.exceptions import PlanningError
from phasewalk.planner import plan
from phasewalk.planner.recapture import (
    advanced_keyframes,
    capture_replan,
    ground_foothold,
    lateral_flow,
    recapture_lateral,
)
from phasewalk.planner.sole import on_sole, sole_pivot
from phasewalk.problem import load_problem

PROBLEM = Path(__file__).resolve().parents[1] / "problems" / "push_recovery.toml"


@pytest.fixture(scope="module")
def nominal():
    return plan(load_problem(PROBLEM))


def _integrate(y0: float, yd0: float, foot: float, omega: float, duration: float) -> np.ndarray:
    """ÿ = ω² (y − y_foot) by scipy (not the closed form)."""
    sol = solve_ivp(lambda _, s: [s[1], omega**2 * (s[0] - foot)], (0.0, duration),
                    [y0, yd0], rtol=1e-11, atol=1e-13)
    return sol.y[:, -1]


def test_lateral_flow_matches_integration():
    a, b = lateral_flow(4.3, 0.37)
    s = a @ np.array([0.03, -0.2]) + b * 0.11
    np.testing.assert_allclose(s, _integrate(0.03, -0.2, 0.11, 4.3, 0.37), atol=1e-9)


def test_no_push_keeps_the_plan(nominal):
    s3 = nominal.steps[2]
    t = 0.5 * (s3.t_start + s3.t_end)
    p, v, _ = nominal.com_at(t)
    new = recapture_lateral(nominal, nominal, 3, t, (p[1], v[1]), 0.05, 0.5)
    for a, b in zip(new.steps, nominal.steps, strict=True):
        assert a.foot[1] == pytest.approx(b.foot[1], abs=1e-9)
        assert a.switch_state[4] == pytest.approx(b.switch_state[4], abs=1e-9)


def test_push_away_from_the_stance_foot_is_caught(nominal):
    """A −0.3 m/s lateral push in a left stance: the new feet bring the CoM, integrated by
    scipy from the pushed state over them, back onto the plan's lateral orbit within two
    steps, while Algorithm 1's rule (the plan in effect's feet) lets it run away."""
    s3 = nominal.steps[2]
    t = 0.5 * (s3.t_start + s3.t_end)
    p, v, _ = nominal.com_at(t)
    pushed = (p[1], v[1] - 0.3)
    new = recapture_lateral(nominal, nominal, 3, t, pushed, 0.05, 0.5)
    assert all(0.05 - 1e-9 <= (1 if b.stance.value == "left" else -1) * (b.foot[1] - a.foot[1])
               <= 0.5 + 1e-9 for a, b in zip(new.steps, new.steps[1:], strict=False))

    def walk(pl):
        s = np.array(pushed, float)
        out = []
        for st in pl.steps[2:]:
            t0 = t if st.index == 3 else st.t_start
            s = _integrate(s[0], s[1], st.foot[1], st.omega, st.t_end - t0)
            out.append(s)
        return np.array(out)

    caught, kept = walk(new), walk(nominal)
    goal = np.array([[s.switch_state[1], s.switch_state[4]] for s in nominal.steps[2:]])
    # from the switch into step 6 on, the new feet's CoM is on the orbit (y within 1 cm,
    # ẏ within 0.03 m/s); the old feet's is off by more than 0.2 m
    assert np.max(np.abs(caught[2:, 0] - goal[2:, 0])) < 0.01
    assert np.max(np.abs(caught[2:, 1] - goal[2:, 1])) < 0.03
    assert np.max(np.abs(kept[2:, 0] - goal[2:, 0])) > 0.2
    # the plan's own states are the integrated ones
    for st, s in zip(new.steps[2:], caught, strict=True):
        assert st.switch_state[1] == pytest.approx(s[0], abs=1e-7)
        assert st.switch_state[4] == pytest.approx(s[1], abs=1e-7)
    pos, vel, _ = new.com_at(t)
    assert (pos[1], vel[1]) == pytest.approx(pushed, abs=1e-9)


def test_bad_step_names_it(nominal):
    with pytest.raises(PlanningError, match="step 42"):
        recapture_lateral(nominal, nominal, 42, 1.0, (0.0, 0.0), 0.05, 0.5)


def _sagittal(x0: float, xd0: float, foot: float, omega: float, duration: float) -> np.ndarray:
    """ẍ = ω² (x − x_foot) by scipy."""
    return _integrate(x0, xd0, foot, omega, duration)


def test_advanced_switch_lands_when_asked(nominal):
    """A quicker step (foot k+1 moved): Algorithm 1's new plan switches at t + remaining, and
    its switch state is the pushed CoM integrated by scipy about foot k for that time."""
    problem = load_problem(PROBLEM)
    s3 = nominal.steps[2]
    t = s3.t_start + 0.4 * s3.duration
    p, v, _ = nominal.com_at(t)
    start = np.r_[p, v] + np.array([0.0, 0.0, 0.0, 0.1, 0.4, 0.0])
    remaining = 0.5 * (s3.t_end - t)
    kf = advanced_keyframes(nominal, 3, t, start, remaining, problem.replanning)
    assert kf.foot_x[1] < nominal.keyframes.foot_x[3]  # foot 4 comes closer: a shorter step
    assert kf.foot_x[2:] == nominal.keyframes.foot_x[4:]
    plans, _ = capture_replan(nominal, problem.planner, problem.replanning, t, start, 3,
                              width_caps=(0.4,), switch_in=remaining)
    new = plans[0][1]
    first = new.steps[0]
    assert first.index == 3 and first.foot[0] == pytest.approx(s3.foot[0])
    # ω_4 follows foot 4's new constructed surface, which the placement took as the old
    # one's: the landing is within 2 ms of the one asked for (measured 0.7 ms)
    assert first.t_end == pytest.approx(t + remaining, abs=2e-3)
    assert first.t_end < s3.t_end - 0.1
    x, xd = _sagittal(start[0], start[3], s3.foot[0], first.omega, first.t_end - t)
    assert first.switch_state[0] == pytest.approx(x, abs=1e-6)
    assert first.switch_state[3] == pytest.approx(xd, abs=1e-6)
    assert new.steps[1].foot[0] == pytest.approx(kf.foot_x[1])


def test_advanced_switch_keeps_the_step_lengths(nominal):
    """A CoM still behind its foot gets the shortest step the bounds allow, and a time in
    which the CoM would stop is refused with the step's name."""
    problem = load_problem(PROBLEM)
    r = problem.replanning
    s3 = nominal.steps[2]
    t = s3.t_start + 0.1 * s3.duration
    p, v, _ = nominal.com_at(t)
    kf = advanced_keyframes(nominal, 3, t, np.r_[p, v], 0.05, r)
    assert kf.foot_x[1] == pytest.approx(s3.foot[0] + r.step_length_min)
    slow = np.r_[p, v] - np.array([0.0, 0.0, 0.0, v[0] - 0.05, 0.0, 0.0])
    with pytest.raises(PlanningError, match="step 3's CoM stops"):
        advanced_keyframes(nominal, 3, t, slow, 0.4, r)


def test_moved_foot_lands_on_a_patch_clear_of_the_risers():
    """The terrain of push_recovery (risers halfway between footholds): a foot meant for a
    riser's neighbourhood lands where its sole (0.2 m, 0.12 m from its centre with the margin)
    is on one patch, at that patch's height, the nearest such place."""
    ground = np.array([[0.6, 0.05], [0.9, 0.14], [1.2, 0.04]])  # risers at 0.75, 1.05
    x, z = ground_foothold(ground, 1.0, 0.12)
    assert (x, z) == pytest.approx((0.93, 0.14))
    x, z = ground_foothold(ground, 1.1, 0.12)
    assert (x, z) == pytest.approx((1.17, 0.04))
    x, z = ground_foothold(ground, 1.0, 0.12, lo=0.95)
    assert (x, z) == pytest.approx((1.17, 0.04))
    x, z = ground_foothold(ground, 0.85, 0.12)
    assert (x, z) == pytest.approx((0.87, 0.14))
    with pytest.raises(PlanningError, match="no terrain patch"):
        ground_foothold(ground, 1.0, 0.12, lo=0.95, hi=1.1)


def _pivot_flow(start: np.ndarray, pivot: np.ndarray, omega: float, duration: float
                ) -> np.ndarray:
    """(x, y, ẋ, ẏ) after ``duration`` of p̈ = ω² (p − pivot), by scipy."""
    def rhs(_, s):
        return [s[2], s[3], omega**2 * (s[0] - pivot[0]), omega**2 * (s[1] - pivot[1])]
    sol = solve_ivp(rhs, (0.0, duration), list(start), rtol=1e-11, atol=1e-13)
    return sol.y[:, -1]


def test_sole_pivot_cancels_a_small_push_at_the_landing(nominal):
    """A push small enough for the sole (u not clipped): the CoM integrated by scipy about the
    moved pivot ends step 3 with the plan's divergent component ξ = p + ṗ/ω (its position and
    rate relative to the plan's differ, their sum does not); about the ankle it does not."""
    s3 = nominal.steps[2]
    t = s3.t_start + 0.5 * s3.duration
    p, v, _ = nominal.com_at(t)
    start = np.r_[p, v] + np.array([0.0, 0.0, 0.0, 0.02, -0.03, 0.0])
    moved = sole_pivot(nominal, 3, t, start, (0.09, 0.055))
    assert moved is not None
    shifted, u = moved
    assert abs(u[0]) < 0.09 and abs(u[1]) < 0.055 and u[0] > 0 > u[1]  # towards the push
    w, tau = s3.omega, s3.t_end - t
    x4 = np.array([start[0], start[1], start[3], start[4]])
    end = _pivot_flow(x4, np.asarray(s3.foot[:2]) + u, w, tau)
    xi_ref = np.array(s3.switch_state[0:2]) + np.array(s3.switch_state[3:5]) / w
    np.testing.assert_allclose(end[0:2] + end[2:4] / w, xi_ref, atol=1e-7)
    ankle = _pivot_flow(x4, np.asarray(s3.foot[:2]), w, tau)
    assert np.max(np.abs(ankle[0:2] + ankle[2:4] / w - xi_ref)) > 0.01
    # the shifted plan plans about the pivot; on_sole puts the ankle back under the same flow
    assert shifted.steps[2].foot[0] == pytest.approx(s3.foot[0] + u[0])
    assert shifted.keyframes.foot_x[2] == pytest.approx(s3.foot[0] + u[0])
    back = on_sole(shifted, 3, s3.foot, u)
    b3 = back.steps[2]
    assert b3.foot == s3.foot and b3.cop == pytest.approx(u)
    assert back.keyframes.foot_x == nominal.keyframes.foot_x
    assert b3.pivot == pytest.approx((s3.foot[0] + u[0], s3.foot[1] + u[1], s3.foot[2]))


def test_pivot_flow_of_a_planned_step_matches_integration(nominal):
    """A step with a planned centre of pressure: the plan's CoM (``com_at``, the ``com``
    Function, the trajectory's ``com_samples``) is the flow about foot + cop (scipy)."""
    from phasewalk.trajectory.output_functions import com_samples

    s3 = nominal.steps[2]
    cop = (0.04, -0.03)
    st = dataclasses.replace(s3, cop=cop)
    pl = dataclasses.replace(nominal, steps=(*nominal.steps[:2], st, *nominal.steps[3:]))
    x0 = np.array([st.start_state[0], st.start_state[1], st.start_state[3], st.start_state[4]])
    tq = st.t_start + 0.6 * st.duration
    ref = _pivot_flow(x0, np.asarray(st.foot[:2]) + np.asarray(cop), st.omega, tq - st.t_start)
    p, v, _ = pl.com_at(tq)
    np.testing.assert_allclose([p[0], p[1], v[0], v[1]], ref, atol=1e-8)
    pf = np.asarray(pl.com(tq)[0]).ravel()
    np.testing.assert_allclose(pf[0:2], ref[0:2], atol=1e-8)
    np.testing.assert_allclose(com_samples(st, [tq])[0, 0:2], ref[0:2], atol=1e-8)
    # the point foot's flow is elsewhere by centimetres
    p0, _, _ = nominal.com_at(tq)
    assert np.max(np.abs(p0[0:2] - ref[0:2])) > 0.01


def test_sole_pivot_refuses_what_it_cannot_do(nominal):
    s3 = nominal.steps[2]
    t = s3.t_start + 0.5 * s3.duration
    p, v, _ = nominal.com_at(t)
    assert sole_pivot(nominal, 3, t, np.r_[p, v], (0.09, 0.055)) is None  # no push
    assert sole_pivot(nominal, 42, t, np.r_[p, v], (0.09, 0.055)) is None
    with pytest.raises(PlanningError, match="step 42"):
        on_sole(nominal, 42, s3.foot, (0.0, 0.0))
