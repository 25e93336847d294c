"""Tests of the hybrid automaton H_PSP (planner/automaton.py)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from phasewalk.planner import Automaton, Plan, Region, plan, pushed_state
from phasewalk.planner.bundles import sagittal_recovery_torque
from phasewalk.problem import Problem, Stance, load_problem


@pytest.fixture(scope="module")
def push_problem(problems_dir) -> Problem:
    """problems/push_recovery.toml."""
    return load_problem(problems_dir / "push_recovery.toml")


@pytest.fixture(scope="module")
def nominal(push_problem: Problem) -> Plan:
    """Its nominal plan."""
    return plan(push_problem)


@pytest.fixture(scope="module")
def automaton(push_problem: Problem, nominal: Plan) -> Automaton:
    """Its automaton."""
    return Automaton.from_plan(nominal, push_problem.robustness)


def test_structure_matches_plan(automaton: Automaton, nominal: Plan) -> None:
    """Modes, domains, guards and edges are the plan's stances and switch positions."""
    assert automaton.modes == (Stance.LEFT, Stance.RIGHT)
    assert len(automaton.domains) == len(automaton.edges) == len(nominal.steps)
    for d, e, s in zip(automaton.domains, automaton.edges, nominal.steps, strict=True):
        assert d.mode is s.stance and e.source_mode is s.stance
        assert e.target_mode is s.stance.other and e.guard_x == s.switch_state[0]
        assert d.x_max == e.guard_x and e.landing_instant == s.t_end
    for e, s in zip(automaton.edges[:-1], nominal.steps[1:], strict=True):
        assert np.allclose(e.reset(nominal.steps[e.source - 1].switch_state), s.start_state,
                           atol=1e-12)
        assert np.allclose(e.post_state, s.start_state, atol=1e-12)


def test_nominal_states_locate_and_lie_in_b(automaton: Automaton, nominal: Plan) -> None:
    """Every nominal state is in B(ε) and in the domain of the step the plan gives for its time."""
    for t in np.linspace(nominal.t_start, nominal.t_end - 1e-6, 57):
        p, v, _ = nominal.com_at(t)
        c = automaton.classify(t, np.r_[p, v])
        assert c.step == nominal.step_at(t).index and c.mode is nominal.step_at(t).stance
        assert c.region is Region.INVARIANT and abs(c.sigma) < 1e-9
        assert abs(c.sigma_lateral) < 1e-9 and not c.finished


def _rollout(s, x0: float, dx0: float, torque, x_end: float, d_max: float, mg: float):
    """scipy: ẍ = ω²(x − x_f) − ω²(τ + τ_d)/(m g), τ_d = −d_max sign(σ), until x = x_end."""
    w2, xf, va2 = s.omega**2, s.foot[0], s.apex_velocity**2

    def sigma(x, dx):
        return dx**2 - w2 * (x - xf) ** 2 - va2

    def rhs(_t, z):
        tau = torque(sigma(z[0], z[1]))
        return [z[1], w2 * (z[0] - xf) - w2 * (tau - d_max * np.sign(sigma(z[0], z[1]))) / mg]

    def reach(_t, z):
        return z[0] - x_end

    def stall(_t, z):
        return z[1] - 1e-6

    reach.terminal = stall.terminal = True
    sol = solve_ivp(rhs, (0, 5.0), [x0, dx0], events=[reach, stall], rtol=1e-10, atol=1e-12,
                    max_step=1e-2, method="DOP853")
    return sol, sigma(sol.y[0], sol.y[1])


def test_classification_agrees_with_worst_disturbance_rollouts(
        push_problem: Problem, automaton: Automaton, nominal: Plan) -> None:
    """Random perturbed states: σ is the orbital deviation of the plan's step (closed form),
    and the sagittal region is what scipy rollouts under the worst disturbance show: B(ε)
    states stay in B(ε), R states reach it within min(ζ̄, x_s − x), states outside R do not
    even with full torque (seeded)."""
    rng = np.random.default_rng(3)
    rb = push_problem.robustness
    mg = nominal.mass * nominal.gravity
    law = sagittal_recovery_torque()

    def recovery(sig: float) -> float:
        return float(law(sig, rb.epsilon, rb.tau_max))

    seen = dict.fromkeys(Region, 0)
    for _ in range(40):
        t = rng.uniform(nominal.t_start, nominal.t_end)
        p, v, _ = nominal.com_at(t)
        st = np.r_[p, v + [rng.normal(0, rng.choice([0.01, 0.15, 0.3])), 0, 0]]
        c = automaton.classify(t, st)
        s = nominal.steps[c.step - nominal.steps[0].index]
        sig = st[3] ** 2 - s.omega**2 * (st[0] - s.foot[0]) ** 2 - s.apex_velocity**2
        assert c.sigma == pytest.approx(sig, abs=1e-9)
        x_s = s.switch_state[0]
        seen[c.sagittal] += 1
        if c.sagittal is Region.INVARIANT:
            _, sigmas = _rollout(s, st[0], st[3], recovery, x_s, rb.disturbance_max, mg)
            assert np.max(np.abs(sigmas)) <= rb.epsilon * (1 + 1e-6)
        elif c.sagittal is Region.RECOVERABLE:
            end = st[0] + min(rb.recovery_phase, x_s - st[0])
            sol, sigmas = _rollout(s, st[0], st[3], recovery, end, rb.disturbance_max, mg)
            assert sol.t_events[0].size == 1 and abs(sigmas[-1]) <= rb.epsilon * (1 + 1e-6)
        else:
            end = st[0] + min(rb.recovery_phase, x_s - st[0])
            sol, sigmas = _rollout(s, st[0], st[3], lambda g: rb.tau_max * np.sign(g), end,
                                   rb.disturbance_max, mg)
            assert sol.t_events[0].size == 0 or abs(sigmas[-1]) > rb.epsilon
    assert all(n >= 3 for n in seen.values()), seen


def test_push_falls_outside_r(push_problem: Problem, automaton: Automaton,
                              nominal: Plan) -> None:
    """The Section 7.3 push (+0.2 m/s at x = 0.7 m) lands mid-step 3, outside B(ε) and R."""
    t, st = pushed_state(nominal, push_problem.push)
    c = automaton.classify(t, st)
    s = nominal.steps[2]
    assert st[0] == pytest.approx(0.7, abs=1e-10) and s.t_start < t < s.t_end
    assert c.step == 3 and c.sigma > c.rho > automaton.epsilon
    assert c.region is Region.OUTSIDE and automaton.needs_replan(t, st)


def test_transitions_fire_at_guards(automaton: Automaton, nominal: Plan) -> None:
    """advance() fires exactly when x reaches x_sw,k, resets z onto the next surface."""
    e = automaton.edges[1]
    before = np.array(nominal.steps[1].switch_state) - [1e-9, 0, 0, 0, 0, 0]
    assert automaton.advance(2, before)[0] == 2
    k, s = automaton.advance(2, nominal.steps[1].switch_state)
    assert k == 3 and np.allclose(s, nominal.steps[2].start_state, atol=1e-12)
    assert e.guard(nominal.steps[1].switch_state)
    k, _ = automaton.advance(1, nominal.steps[-1].switch_state)
    assert k == len(nominal.steps) + 1
