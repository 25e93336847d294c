"""Tests of the hybrid automaton H_PSP (planner/automaton.py)."""

from __future__ import annotations

import numpy as np
import pytest

from phasewalk.planner import Automaton, Plan, Region, plan, pushed_state, sagittal_bundles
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


def test_classification_matches_bundles(automaton: Automaton, nominal: Plan) -> None:
    """Random perturbed states: σ, ρ and the sagittal region equal bundles.py's (seeded)."""
    rng = np.random.default_rng(3)
    um = automaton.u_max
    for _ in range(200):
        t = rng.uniform(nominal.t_start, nominal.t_end)
        p, v, _ = nominal.com_at(t)
        st = np.r_[p, v + [rng.normal(0, 0.15), 0, 0]]
        c = automaton.classify(t, st)
        s = nominal.steps[c.step - nominal.steps[0].index]
        sig, in_b, rho, in_r, _ = (float(o) for o in sagittal_bundles()(
            st[0], st[3], s.foot[0], s.omega, s.apex_velocity, s.switch_state[0],
            automaton.epsilon, um, automaton.recovery_phase))
        assert c.sigma == pytest.approx(sig, abs=1e-12) and c.rho == pytest.approx(rho, abs=1e-12)
        expect = Region.INVARIANT if in_b else (Region.RECOVERABLE if in_r else Region.OUTSIDE)
        assert c.sagittal is expect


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
