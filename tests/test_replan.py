"""Tests of the re-planning NLP (planner/replan.py) on the Section 7.3 push."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from phasewalk.exceptions import PhasewalkError, ProblemError, ReplanError
from phasewalk.planner import (
    Automaton,
    Plan,
    Region,
    orbital_energy,
    plan,
    pushed_state,
    ReplanSolver,
    solve_replan,
)
from phasewalk.problem import Problem, Replanning, ReplanStrategy, load_problem


@pytest.fixture(scope="module")
def case(problems_dir) -> tuple[Problem, Plan, float, np.ndarray]:
    """The push problem, its nominal plan, the push time and the pushed state."""
    problem = load_problem(problems_dir / "push_recovery.toml")
    nominal = plan(problem)
    t, state = pushed_state(nominal, problem.push)
    return problem, nominal, t, state


def _settings(strategy: ReplanStrategy, horizon: int = 1, **bounds: float) -> Replanning:
    return Replanning(strategy=strategy, horizon=horizon, **bounds)


def _rejoins(result, nominal: Plan, horizon: int) -> None:
    """Keyframes after the horizon, and the phase-space plan there, are the original ones."""
    new, first = result.plan, 2  # the push acts in step 3 (position 2)
    for a, b in zip(new.steps[horizon + 1:], nominal.steps[first + horizon + 1:], strict=True):
        assert a.index == b.index and a.foot[0] == b.foot[0]
        assert a.apex_velocity == pytest.approx(b.apex_velocity, abs=1e-9)
        assert np.allclose(a.surface, b.surface, atol=1e-12)
        assert a.omega == pytest.approx(b.omega, abs=1e-9)
    for a, b in zip(new.steps[horizon + 1:-1], nominal.steps[first + horizon + 1:-1],
                    strict=True):
        assert a.switch_state[0] == pytest.approx(b.switch_state[0], abs=1e-9)
        assert a.switch_state[3] == pytest.approx(b.switch_state[3], abs=1e-9)


@pytest.mark.parametrize("strategy", [ReplanStrategy.KEYFRAME, ReplanStrategy.COM_SURFACE,
                                      ReplanStrategy.SWITCHING_INSTANT,
                                      ReplanStrategy.COMBINED])
def test_replan_through_pushed_state_and_rejoins(case, strategy: ReplanStrategy) -> None:
    """Each strategy's plan passes through the pushed state (1e-8) and rejoins the keyframes."""
    problem, nominal, t, state = case
    result = solve_replan(nominal, problem.planner, _settings(strategy), t, state)
    assert isinstance(result.plan, Plan) and result.status == "Solve_Succeeded"
    p, v, _ = result.plan.com_at(t)
    assert np.allclose(p[:2], state[:2], atol=1e-8) and np.allclose(v[:2], state[3:5],
                                                                       atol=1e-8)
    s0 = result.plan.steps[0]
    e_state = float(orbital_energy()(state[0], state[3], s0.omega, s0.foot[0]))
    assert 2 * e_state == pytest.approx(s0.apex_velocity**2, abs=1e-8)
    _rejoins(result, nominal, 1)
    assert Automaton.from_plan(result.plan, problem.robustness).classify(
        t, state).region is Region.INVARIANT


def test_keyframe_replan_moves_next_foot_forward(case) -> None:
    """Fig. 7a: the keyframe re-plan places foot 4 further forward, lateral feet re-searched."""
    problem, nominal, t, state = case
    result = solve_replan(nominal, problem.planner, _settings(ReplanStrategy.KEYFRAME), t, state)
    new, old = result.plan.steps[1], nominal.steps[3]
    assert new.foot[0] > old.foot[0] + 0.01
    assert abs(new.foot[1] - old.foot[1]) > 1e-4
    r = problem.replanning
    for a, b in zip(result.plan.steps[:-1], result.plan.steps[1:], strict=True):
        assert r.step_width_min <= abs(b.foot[1] - a.foot[1]) <= r.step_width_max
        assert r.step_length_min <= b.foot[0] - a.foot[0] <= r.step_length_max
        assert r.omega_min <= b.omega <= r.omega_max


@pytest.mark.parametrize("strategy", [ReplanStrategy.KEYFRAME, ReplanStrategy.COM_SURFACE])
def test_longer_horizon_never_costs_more(case, strategy: ReplanStrategy) -> None:
    """H = 1, 2, 3 all solve, rejoin after H steps, and cost(H+1) ≤ cost(H) (+1e-9)."""
    problem, nominal, t, state = case
    costs = []
    for h in (1, 2, 3):
        result = solve_replan(nominal, problem.planner, _settings(strategy, h), t, state)
        _rejoins(result, nominal, h)
        costs.append(result.cost)
    assert costs[1] <= costs[0] + 1e-9 and costs[2] <= costs[1] + 1e-9


def test_warm_start_gives_same_solution(case) -> None:
    """Warm-started from the solution for another push (0.03 m/s weaker), the solve reaches
    the cold solve's cost (1e-9) in fewer iterations."""
    problem, nominal, t, state = case
    settings = _settings(ReplanStrategy.KEYFRAME)
    solver = ReplanSolver(1, ReplanStrategy.KEYFRAME, problem.planner.gravity)
    cold = solver.solve(nominal, problem.planner, settings, t, state, warm_start=False)
    other = solver.solve(nominal, problem.planner, settings, t, state - [0, 0, 0, 0.03, 0, 0],
                         warm_start=False)  # leaves its own solution as the next warm start
    assert abs(other.cost - cold.cost) > 1e-6  # a different problem, not the stored one
    warm = solver.solve(nominal, problem.planner, settings, t, state)
    assert warm.cost == pytest.approx(cold.cost, abs=1e-9)
    assert warm.iterations < cold.iterations  # measured 5 against 6 (1 from its own solution)


def test_sqpmethod_agrees_with_ipopt(case) -> None:
    """The same NLP solved by sqpmethod/qrqp reaches IPOPT's cost (1e-6)."""
    problem, nominal, t, state = case
    settings = _settings(ReplanStrategy.KEYFRAME)
    ip = solve_replan(nominal, problem.planner, settings, t, state)
    sqp = solve_replan(nominal, problem.planner, settings, t, state, solver="sqpmethod")
    assert sqp.cost == pytest.approx(ip.cost, abs=1e-6)


def test_infeasible_bounds_raise_replan_error(case) -> None:
    """Step lengths ≥ 0.35 m around a 0.6 m gap exclude every re-plan: ReplanError + status."""
    problem, nominal, t, state = case
    settings = _settings(ReplanStrategy.KEYFRAME, step_length_min=0.35)
    solver = ReplanSolver(1, ReplanStrategy.KEYFRAME, problem.planner.gravity)
    solver.solve(nominal, problem.planner, _settings(ReplanStrategy.KEYFRAME), t, state)
    with pytest.raises(ReplanError, match="ipopt failed with status") as info:
        solver.solve(nominal, problem.planner, settings, t, state)
    assert info.value.solver == "ipopt" and info.value.status != "Solve_Succeeded"
    # The next, feasible re-plan of the same solver still succeeds (no poisoned warm start).
    ok = solver.solve(nominal, problem.planner, _settings(ReplanStrategy.KEYFRAME), t, state)
    assert ok.status == "Solve_Succeeded"


def test_inconsistent_settings_raise_problem_error(case) -> None:
    """Crossed bounds, strategy none and a horizon past the landing target name the field."""
    problem, nominal, t, state = case
    with pytest.raises(ProblemError, match="omega_min"):
        Replanning(omega_min=5.0, omega_max=3.0)
    with pytest.raises(PhasewalkError, match="replanning.strategy"):
        solve_replan(nominal, problem.planner, _settings(ReplanStrategy.NONE), t, state)
    with pytest.raises(ProblemError, match=r"replanning.horizon = 5: must be <= 4"):
        solve_replan(nominal, problem.planner, _settings(ReplanStrategy.KEYFRAME, 5), t, state)


def test_replan_from_nominal_state_is_nominal(case) -> None:
    """From the unpushed state the re-plan keeps the original keyframes (cost < 1e-12)."""
    problem, nominal, t, _ = case
    p, v, _ = nominal.com_at(t)
    result = solve_replan(nominal, problem.planner, _settings(ReplanStrategy.KEYFRAME), t, np.r_[p, v])
    assert result.cost < 1e-12
    for a, b in zip(result.plan.steps, nominal.steps[2:], strict=True):
        assert a.t_end == pytest.approx(b.t_end, abs=1e-8)
        assert np.allclose(a.foot, b.foot, atol=1e-8)
    assert dataclasses.is_dataclass(result)


def test_a_failed_ipopt_replan_prints_nothing(capfd) -> None:
    """A re-planning NLP solve that fails on NaN evaluations (IPOPT's Invalid_Number_Detected,
    as a follow-up re-plan from a state with negative orbital energy does) reports it in its
    status and writes nothing to stderr: CasADi's "Failed to calculate multipliers" warning
    came from the cost's sensitivity lam_p, which nobody reads."""
    from phasewalk.planner import replan_solver

    solver = replan_solver(1, ReplanStrategy.KEYFRAME, 9.81).solver
    capfd.readouterr()
    solver(x0=np.zeros(solver.size_in("x0")[0]), p=np.full(solver.size_in("p")[0], np.nan),
           lbg=-np.inf, ubg=np.inf)
    assert solver.stats()["return_status"] == "Invalid_Number_Detected"
    assert "Failed to calculate multipliers" not in capfd.readouterr().err


def _reference_solve(solver: ReplanSolver, nominal: Plan, problem: Problem, r: Replanning,
                     t: float, state: np.ndarray, swing: np.ndarray | None
                     ) -> tuple[float, np.ndarray]:
    """The route before the solver kept its bounds: every argument built here from the NLP's
    own data as plain lists, the NLP called directly (cold start)."""
    from phasewalk.planner.replan import ReplanWeights, _parameters

    built, kf, j, h = solver.built, nominal.keyframes, 2, solver.horizon
    s = [float(v) for v in state]
    p, surfaces, omegas = _parameters(nominal, r, ReplanWeights(), j, t, s, swing, h)
    lbg = [0.0] * built.n_equalities + list(built.lbg_switch) \
        + [r.step_length_min] * built.n_lengths + [r.step_width_min] * built.n_widths
    if swing is None:
        lbg[built.reach_row] = -np.inf
    ubg = [0.0] * built.n_equalities + list(built.ubg_switch) \
        + [r.step_length_max] * built.n_lengths + [r.step_width_max] * built.n_widths
    x0, lbx, ubx = [], [], []
    for name in built.variables:
        kind, i = name.rsplit("_", 1)
        q = j + int(i)
        value, lo, hi = {
            "x_foot": (kf.foot_x[q], -np.inf, np.inf),
            "apex_velocity": (kf.apex_velocity[q], r.apex_velocity_min, r.apex_velocity_max),
            "a": (surfaces[q][0], -np.inf, np.inf), "c": (surfaces[q][2], -np.inf, np.inf),
            "omega": (omegas[q], r.omega_min, r.omega_max)}[kind]
        x0.append(value)
        lbx.append(lo)
        ubx.append(hi)
    sol = built.solver(x0=x0, p=list(p), lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    assert built.solver.stats()["success"]
    return float(sol["f"]), np.asarray(sol["x"]).ravel()


def test_kept_bounds_follow_the_settings(case) -> None:
    """One solver re-planning with bounds that change between re-plans (a binding apex
    velocity maximum, the default, with and without the swing reach) gives bit for bit the
    cost and solution of the NLP called with every argument built afresh."""
    problem, nominal, t, state = case
    strategy = ReplanStrategy.COMBINED
    base = _settings(strategy, horizon=2)
    solver = ReplanSolver(2, strategy, problem.planner.gravity)
    free = solver.solve(nominal, problem.planner, base, t, state, step=3, warm_start=False)
    v_max = max(free.keyframes.apex_velocity[1:3]) - 0.02  # binds: the solution moves
    tight = dataclasses.replace(base, apex_velocity_max=v_max)
    swing = np.array(nominal.steps[1].foot)  # the lift-off foothold of step 3's swing
    costs = []
    for r, sw in ((tight, None), (base, None), (base, swing), (tight, swing), (tight, None)):
        res = solver.solve(nominal, problem.planner, r, t, state, step=3, warm_start=False,
                           swing_foot=sw)
        cost, x = _reference_solve(solver, nominal, problem, r, t, state, sw)
        assert res.cost == cost
        assert np.array_equal(np.asarray(solver._warm[0]).ravel(), x)
        assert max(res.keyframes.apex_velocity[1:3]) <= r.apex_velocity_max + 1e-8
        costs.append(cost)
    assert costs[0] > free.cost + 1e-6 and costs[1] == free.cost  # the bound binds


def test_a_replacement_solver_called_through_a_buffer_is_the_plain_call(case) -> None:
    """The sqpmethod solver given as a replacement Function (called through a one-call buffer
    with arrays, certified by the KKT certificate) gives bit for bit the cost, keyframes and
    plan of the same solver called with DM (``solver="sqpmethod"``, its own statistics)."""
    problem, nominal, t, state = case
    settings = _settings(ReplanStrategy.KEYFRAME)
    g = problem.planner.gravity
    plain = ReplanSolver(1, ReplanStrategy.KEYFRAME, g, "sqpmethod")
    buffered = ReplanSolver(1, ReplanStrategy.KEYFRAME, g, plain.built.solver)
    assert buffered.replacement and not plain.replacement
    for dv in (0.0, 0.05, -0.05):
        pushed = state + [0, 0, 0, dv, 0, 0]
        a = plain.solve(nominal, problem.planner, settings, t, pushed, warm_start=False)
        b = buffered.solve(nominal, problem.planner, settings, t, pushed, warm_start=False)
        assert b.status.startswith("KKT_certified")
        assert (a.cost, a.keyframes, a.plan.steps, a.plan.y_line) == \
            (b.cost, b.keyframes, b.plan.steps, b.plan.y_line)
    shifted = dataclasses.replace(nominal, y_line=nominal.y_line + 0.01)  # not initial_y
    res = buffered.solve(shifted, problem.planner, settings, t, state, warm_start=False)
    assert res.plan.y_line == shifted.y_line  # a re-plan keeps the plan's walking line
