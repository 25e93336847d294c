"""The prospects' CoM roll-out (sim/prospects.py) against scipy integrations of the PIPM."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from phasewalk.model.biped import load_biped
from phasewalk.planner import plan
from phasewalk.problem import load_problem
from phasewalk.sim.prospects import _rollout, predict
from phasewalk.sim.reference import StepReference
from phasewalk.trajectory import generate

PROBLEM = Path(__file__).resolve().parents[1] / "problems" / "push_recovery.toml"


@pytest.fixture(scope="module")
def nominal():
    return plan(load_problem(PROBLEM))


def _state(pl, t):
    p, v, _ = pl.com_at(t)
    return np.r_[p, v]


def _integrate(y0, yd0, foot, omega, duration, u):
    sol = solve_ivp(lambda _, s: [s[1], omega**2 * (s[0] - foot - u)], (0.0, duration),
                    [y0, yd0], rtol=1e-11, atol=1e-13)
    return sol.y[:, -1]


def test_a_state_on_the_plan_rolls_out_the_plan(nominal):
    """With or without the centre of pressure, the plan's own state rolls out the plan's CoM
    over the next step (u = 0: nothing to pull back)."""
    s3, s4 = nominal.steps[2], nominal.steps[3]
    t = s3.t_start + 0.3 * s3.duration
    ts = np.linspace(s4.t_start, s4.t_end - 1e-6, 5)
    want = np.array([_state(nominal, x)[0:2] for x in ts]).T
    for cop in ((0.0, 0.0), (0.09, 0.055)):
        p, _, _ = _rollout(nominal, 3, t, _state(nominal, t), ts, 4, cop)
        np.testing.assert_allclose(p[0:2], want, atol=1e-6)


def test_a_pushed_state_is_pulled_back_by_the_sole(nominal):
    """A +0.3 m/s lateral push: the point-foot roll-out matches scipy's point-foot flow; with
    the sole's lateral reach the deviation saturates the centre of pressure (u = +0.055 m
    throughout the step, far above COP_GAIN's linear range), and the roll-out matches scipy's
    flow about the foot shifted by it, ending less far out."""
    s3 = nominal.steps[2]
    t = s3.t_start + 0.3 * s3.duration
    x = _state(nominal, t) + np.array([0.0, 0.0, 0.0, 0.0, 0.3, 0.0])
    ts = np.array([t, s3.t_end - 1e-6])
    free, _, _ = _rollout(nominal, 3, t, x, ts, 3)
    held, _, acc = _rollout(nominal, 3, t, x, ts, 3, (0.09, 0.055))
    tau = ts[-1] - t
    y_free = _integrate(x[1], x[4], s3.foot[1], s3.omega, tau, 0.0)
    y_held = _integrate(x[1], x[4], s3.foot[1], s3.omega, tau, 0.055)
    assert free[1, -1] == pytest.approx(y_free[0], abs=1e-7)
    assert held[1, -1] == pytest.approx(y_held[0], abs=1e-7)
    assert held[1, -1] < free[1, -1] - 0.05
    # the flow's acceleration is the PIPM's about the shifted foot
    assert acc[1, -1] == pytest.approx(s3.omega**2 * (held[1, -1] - s3.foot[1] - 0.055),
                                       abs=1e-6)


def test_predict_uses_the_point_foot_unless_given_the_sole():
    """predict's default roll-out is the point-foot flow (what the adoption rule was
    calibrated on); the sole's reach pulls a pushed CoM back and keeps it within the legs'
    reach longer. (A name clash once replaced the reach by the running CoP margin, inf.)"""
    problem = load_problem(PROBLEM)
    biped = load_biped(problem.urdf_path())
    pl = plan(problem)
    nominal = generate(pl, biped, problem.trajectory)
    s3 = pl.steps[2]
    t = s3.t_start + 0.3 * s3.duration
    p, dp, _ = nominal.step_reference(3, t)
    q, v = biped.solve_inverse_kinematics(s3.stance, p, dp, s3.foot)
    v = np.array(v, float)
    v[1] += 0.35  # a lateral push of the base (the CoM moves with it)
    ref = StepReference(nominal, pl)
    args = (biped, problem.control, pl, ref, 3, t, np.asarray(q, float), v, 2,
            nominal.com_offset)
    point = predict(*args)
    assert predict(*args, cop_reach=(0.0, 0.0)) == point
    held = predict(*args, cop_reach=(0.09, 0.055))
    assert np.isfinite(point.reach)
    assert held.reach > point.reach + 0.05


@pytest.mark.parametrize("kp, kd", [(400.0, 40.0), (400.0, 25.0), (100.0, 40.0)])
def test_tracking_error_decay_matches_integration(kp, kd):
    """The closed-form error of ÿ = −K_P y − K_D ẏ (critically, under- and over-damped)
    against scipy's integration of the same ODE."""
    from scipy.integrate import solve_ivp

    from phasewalk.problem import Control
    from phasewalk.sim.prospects import _error

    control = Control(kp=kp, kd=kd)
    y0 = np.linspace(-0.05, 0.04, 9)
    dy0 = np.linspace(0.3, -0.2, 9)
    tau = np.array([0.0, 0.013, 0.05, 0.12, 0.3])
    y, dy, ddy = _error(control, y0, dy0, tau)
    for i in range(9):
        sol = solve_ivp(lambda _, x: [x[1], -kp * x[0] - kd * x[1]], (0.0, tau[-1]),
                        [y0[i], dy0[i]], t_eval=tau, rtol=1e-11, atol=1e-13)
        np.testing.assert_allclose(y[i], sol.y[0], atol=1e-9)
        np.testing.assert_allclose(dy[i], sol.y[1], atol=1e-8)
        np.testing.assert_allclose(ddy[i], -kp * sol.y[0] - kd * sol.y[1], atol=1e-6)


def test_generated_prediction_samples_match_the_symbolic_ones():
    """The adoption check's generated prediction twins (compiled once into the user's cache)
    give the symbolic Function's IK, inputs and contact wrench on perturbed reference samples,
    and a prediction through them equals the symbolic one."""
    from phasewalk.codegen import c_compiler
    from phasewalk.problem import Stance
    from phasewalk.sim.prospects import PredictionFunctions, generated_samples, prediction_sample

    if c_compiler() is None:
        pytest.skip("no C compiler")
    problem = load_problem(PROBLEM)
    biped = load_biped(problem.urdf_path())
    twins = generated_samples(biped)
    pl = plan(problem)
    nominal = generate(pl, biped, problem.trajectory)
    s3 = next(s for s in pl.steps if s.index == 3)
    rng = np.random.default_rng(5)
    for t in np.linspace(s3.t_start + 0.05, s3.t_end - 0.05, 4):
        p, dp, ddp = nominal.step_reference(3, float(t))
        p = p + rng.normal(0.0, 0.005, 9)
        args = (p, dp, ddp, np.asarray(s3.foot))
        ref = np.asarray(prediction_sample(biped, s3.stance)(*args)).ravel()
        out = np.asarray(twins[s3.stance](*args)).ravel()
        np.testing.assert_allclose(out, ref, rtol=1e-9, atol=1e-9)
    q, v = biped.solve_inverse_kinematics(s3.stance, *nominal.step_reference(3, 1.3)[:2],
                                          np.asarray(s3.foot))
    v = v.copy()
    v[1] += 0.3
    r = StepReference(nominal, pl)
    args = (3, 1.3, q, v, 3, nominal.com_offset)
    a = predict(biped, problem.control, pl, r, *args)
    b = predict(biped, problem.control, pl, r, *args,
                functions=PredictionFunctions(biped, twins))
    assert b.joint_margin == pytest.approx(a.joint_margin, abs=1e-9)
    assert b.torque_margin == pytest.approx(a.torque_margin, abs=1e-7)
    assert b.reach == a.reach and b.cop_margin == pytest.approx(a.cop_margin, abs=1e-9)
    assert Stance.RIGHT in twins


def test_buffered_prediction_samples_are_the_plain_calls():
    """PredictionFunctions.evaluate (the generated map through a buffer made for the call)
    gives the plain call's 36×n samples bit for bit, NaN where a perturbed pose is out of
    reach, for 14 and 6 samples of both stances, and may be called again (the generated
    code's work memory is free after each call)."""
    from phasewalk.codegen import c_compiler
    from phasewalk.problem import Stance
    from phasewalk.sim.prospects import PredictionFunctions, generated_samples

    if c_compiler() is None:
        pytest.skip("no C compiler")
    problem = load_problem(PROBLEM)
    biped = load_biped(problem.urdf_path())
    fns = PredictionFunctions(biped, generated_samples(biped))
    nominal = generate(plan(problem), biped, problem.trajectory)
    rng = np.random.default_rng(3)
    for s in nominal.plan.steps[2:4]:
        for n in (14, 6):
            ts = np.linspace(s.t_start, s.t_end - 1e-3, n)
            pr = np.array([nominal.step_reference(s.index, float(t)) for t in ts])
            p, dp, ddp = (pr[:, i, :].T for i in range(3))
            p = p + rng.normal(0.0, 0.01, p.shape)
            p[0:3, -1] += [0.0, 0.0, 0.5]  # a hip out of the legs' reach
            ankle = np.asarray(s.foot, float)
            plain = np.asarray(fns(s.stance, n)(p, dp, ddp, ankle))
            for _ in range(2):
                got = fns.evaluate(s.stance, p, dp, ddp, ankle)
                np.testing.assert_array_equal(got, plain)
            assert np.isnan(got[:, -1]).any() and np.isfinite(got[:, 0]).all()
    assert {s.stance for s in nominal.plan.steps[2:4]} == set(Stance)


def test_predict_carries_the_point_flow_as_the_rollout_computes_it(nominal, monkeypatch):
    """predict's step-to-step point-foot roll-out (no sole law) gives the prospect that
    _rollout (checked against scipy above) gives when called for every step."""
    import phasewalk.sim.prospects as pros

    problem = load_problem(PROBLEM)
    biped = load_biped(problem.urdf_path())
    pl = nominal.plan if hasattr(nominal, "plan") else nominal
    traj = generate(pl, biped, problem.trajectory)
    s3 = next(s for s in pl.steps if s.index == 3)
    t = s3.t_start + 0.4 * s3.duration
    p, dp, _ = traj.step_reference(3, t)
    q, v = biped.solve_inverse_kinematics(s3.stance, p, dp, np.asarray(s3.foot))
    v = v.copy()
    v[0:2] += (0.1, -0.25)
    ref = StepReference(traj, pl)
    args = (3, t, q, v, 3, traj.com_offset)
    fast = predict(biped, problem.control, pl, ref, *args)
    calls = []

    def spy(*a, **k):
        calls.append(a[-1] if len(a) > 6 else k.get("cop"))
        return _rollout(*a, **k)

    # the same prediction with every step through _rollout: a tiny sole reach takes that path
    # (its law's clip keeps u within 1e-12 m, far below what moves the margins)
    monkeypatch.setattr(pros, "_rollout", spy)
    slow = predict(biped, problem.control, pl, ref, *args, cop_reach=(1e-12, 1e-12))
    assert calls
    assert fast.reach == pytest.approx(slow.reach, abs=1e-9)
    for name in ("joint_margin", "cop_margin", "friction_margin", "torque_margin"):
        assert getattr(fast, name) == pytest.approx(getattr(slow, name), abs=1e-6)
