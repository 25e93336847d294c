"""Benchmark of re-planning after the Section 7.3 push (problems/push_recovery.toml).

The one-step keyframe re-plan (IPOPT, warm-started from the previous solve of the same NLP,
plus building the new Plan) beside a cold solve of the same NLP and beside the nominal
Algorithm 1 plan, all measured in the same run; and the 3-step horizon.
"""

from __future__ import annotations

import dataclasses

import casadi as ca

from phasewalk.bench.core import Row, time_call
from phasewalk.bundled import bundled_problem
from phasewalk.planner import plan, pushed_state, replan
from phasewalk.planner.automaton import Automaton, classifier
from phasewalk.problem import load_problem

__all__ = ["suite"]

_PROBLEM = "push_recovery.toml"


def suite(quick: bool) -> list[Row]:
    """Time the H = 1 and H = 3 keyframe re-plans after the push, beside cold and Algorithm 1.

    Args:
        quick: Fewer repeats (for CI smoke runs).
    """
    problem = load_problem(bundled_problem(_PROBLEM))
    nominal = plan(problem)
    t, state = pushed_state(nominal, problem.push)
    repeats = 5 if quick else 30
    one = problem.replanning
    three = dataclasses.replace(one, horizon=3)
    replan(nominal, problem.planner, one, t, state)  # builds the NLP once
    replan(nominal, problem.planner, three, t, state)
    warm = time_call(lambda: replan(nominal, problem.planner, one, t, state), repeats=repeats)
    cold = time_call(lambda: replan(nominal, problem.planner, one, t, state, warm_start=False),
                     repeats=repeats)
    nominal_t = time_call(lambda: plan(problem), repeats=repeats)
    warm3 = time_call(lambda: replan(nominal, problem.planner, three, t, state),
                      repeats=repeats)
    auto = Automaton.from_plan(nominal, problem.robustness)
    fn, table = classifier(len(auto.domains)), auto.table
    rb = problem.robustness
    u_max = rb.tau_max / (nominal.mass * nominal.gravity)
    classify = time_call(lambda: auto.classify(t, state), repeats=repeats, number=200)
    direct = time_call(lambda: fn(t, ca.DM(state), table, rb.epsilon, u_max, rb.recovery_phase),
                       repeats=repeats, number=200)
    return [
        Row("automaton classification of a CoM state (every control tick)", classify,
            "classifier Function called with DM inputs", direct, "< 50 µs", 5e-5),
        Row("re-plan after push, H = 1 keyframe (IPOPT warm start + Plan)", warm,
            "same NLP, cold start", cold, "< 20 ms", 0.02),
        Row("re-plan after push, H = 1 keyframe (IPOPT warm start + Plan)", warm,
            "nominal Algorithm 1 plan", nominal_t, "< 20 ms", 0.02),
        Row("re-plan after push, H = 3 keyframe (IPOPT warm start + Plan)", warm3,
            "H = 1 re-plan", warm),
    ]
