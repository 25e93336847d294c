"""When the supervisor re-plans again after a disturbance (sim/supervisor.py FOLLOW_UP_STEPS)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from phasewalk.model.biped import load_biped
from phasewalk.planner import plan
from phasewalk.planner.automaton import Region
from phasewalk.problem import Adoption, Stance, load_problem
from phasewalk.sim.reference import TickState
from phasewalk.sim.supervisor import FOLLOW_UP_DELAY, FOLLOW_UP_STEPS, Replanner
from phasewalk.trajectory import generate

PROBLEM = Path(__file__).resolve().parents[1] / "problems" / "push_recovery.toml"
OUT, IN = Region.OUTSIDE.value, Region.RECOVERABLE.value


def _state(t: float, step: int) -> TickState:
    return TickState(t, np.zeros(12), np.zeros(12), step, Stance.LEFT)


def test_follow_ups_once_per_step_after_a_disturbance_outside_r():
    problem = load_problem(PROBLEM)
    biped = load_biped(problem.urdf_path())
    pl = plan(problem)
    sup = Replanner(problem, biped, pl, generate(pl, biped, problem.trajectory), enabled=False)
    assert not sup._follow_up(_state(1.0, 2), OUT)  # no disturbance yet
    sup._disturbed = 3
    sup._entered = (4, 1.7)
    assert not sup._follow_up(_state(1.6, 3), OUT)  # the disturbed step itself
    assert not sup._follow_up(_state(1.7 + 0.5 * FOLLOW_UP_DELAY, 4), OUT)  # just landed
    assert not sup._follow_up(_state(1.8, 4), IN)  # inside R
    assert sup._follow_up(_state(1.8, 4), OUT)
    sup._followed.add(4)
    assert not sup._follow_up(_state(1.9, 4), OUT)  # once per step
    last = 3 + FOLLOW_UP_STEPS
    sup._entered = (last, 2.8)
    assert sup._follow_up(_state(2.9, last), OUT)  # the last step that follows up
    sup._entered = (3 + FOLLOW_UP_STEPS + 1, 3.0)
    assert not sup._follow_up(_state(3.2, 3 + FOLLOW_UP_STEPS + 1), OUT)  # too late
    always = problem.replace(replanning=dataclasses.replace(problem.replanning,
                                                            adoption=Adoption.ALWAYS))
    sup.problem = always  # the paper's supervisor re-plans only at detections
    sup._entered = (5, 2.2)
    assert not sup._follow_up(_state(2.4, 5), OUT)
