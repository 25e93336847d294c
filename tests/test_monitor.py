"""The supervisor's per-tick classification and detection as one native call
(:mod:`phasewalk.sim.monitor`) against the Python path it replaces.

The reference is the path before: ``Automaton.classify`` of ``NominalTrajectory.com_state`` and
the detector's numpy code (copied below as it was in ``sim/supervisor.py``), fed the ticks of
a pushed walk (``push_recovery`` with re-planning off: the push's velocity jump is detected,
the state leaves R), tick by tick, beside a :class:`~phasewalk.sim.supervisor.Replanner`.
"""

from __future__ import annotations

import numpy as np
import pytest

from phasewalk.bundled import bundled_problem
from phasewalk.model import load_biped
from phasewalk.planner import plan
from phasewalk.planner.automaton import Automaton
from phasewalk.problem import load_problem
from phasewalk.sim import simulate
from phasewalk.sim.monitor import TickMonitor, monitor_function
from phasewalk.sim.reference import TickState
from phasewalk.sim.supervisor import Replanner
from phasewalk.trajectory import generate


class _Detector:
    """The detector's Python path (``Replanner._detect`` before the monitor)."""

    def __init__(self, threshold: float) -> None:
        self.threshold = threshold
        self.prev_v = self.prev_dv = None
        self.prev_step = -1
        self.jump = None

    def __call__(self, step: int, v_hip: np.ndarray) -> None:
        if step != self.prev_step:
            self.prev_v, self.prev_dv, self.prev_step = None, None, step
            self.jump = None
        if self.prev_v is not None:
            dv = v_hip - self.prev_v
            if self.prev_dv is not None:
                jump = dv - self.prev_dv
                if np.linalg.norm(jump) > self.threshold:
                    self.jump = jump if self.jump is None else self.jump + jump
                    dv = self.prev_dv
            self.prev_dv = dv
        self.prev_v = v_hip.copy()


@pytest.fixture(scope="module")
def pushed_walk():
    """The ticks (TickState) of push_recovery's first 1.8 s, re-planning off."""
    problem = load_problem(bundled_problem("push_recovery.toml"))
    biped = load_biped(problem.urdf_path())
    p = plan(problem)
    nominal = generate(p, biped, problem.trajectory)
    states: list[TickState] = []

    def record(state: TickState) -> None:
        states.append(state)

    simulate(problem, nominal, plan=p, biped=biped, supervisor=record, duration=1.8)
    return problem, biped, p, nominal, states


def test_monitor_classifies_and_detects_as_the_python_path(pushed_walk) -> None:
    """Every tick: the same step, regions and finished flag, σ_x, ρ, σ_y to 1e-12, and the
    same detections (the estimated jump equal to 1e-12 after every tick), from the
    Replanner's one call and from the Python path; the walk's push is detected and leaves R."""
    problem, biped, p, nominal, states = pushed_walk
    automaton = Automaton.from_plan(p, problem.robustness)
    threshold = problem.replanning.detection_threshold
    monitor = TickMonitor(monitor_function(len(p.steps)), automaton, nominal.com_offset,
                          threshold)
    sup = Replanner(problem, biped, p, nominal, enabled=False)
    ref = _Detector(threshold)
    detections = outside = 0
    for state in states:
        c = automaton.classify(state.t, nominal.com_state(state.q, state.v))
        view = monitor(state.t, state.q, state.v, detect=False)
        got = monitor.classification(view)
        assert (got.step, got.mode, got.region, got.sagittal, got.lateral, got.finished) == \
            (c.step, c.mode, c.region, c.sagittal, c.lateral, c.finished)
        np.testing.assert_allclose([got.sigma, got.rho, got.sigma_lateral],
                                   [c.sigma, c.rho, c.sigma_lateral], rtol=0, atol=1e-12)
        before = None if ref.jump is None else ref.jump.copy()
        ref(state.step, np.asarray(state.v[0:3]))
        sup(state)
        assert sup.regions[-1] == c.region.value
        if ref.jump is None:
            assert sup._jump is None  # noqa: SLF001 - the detector's state is the check
        else:
            np.testing.assert_allclose(sup._jump, ref.jump, rtol=0, atol=1e-12)  # noqa: SLF001
            detections += before is None or not np.array_equal(before, ref.jump)
        outside += c.region.value == 2
    assert detections >= 1 and outside >= 1  # the push is seen, and it leaves R


def test_monitor_keeps_its_memory_when_not_detecting(pushed_walk) -> None:
    """A tick with detect=False reports no jump and leaves the detector's memory as it was
    (the supervisor's rest after a hand-over)."""
    problem, _, p, nominal, states = pushed_walk
    automaton = Automaton.from_plan(p, problem.robustness)
    monitor = TickMonitor(monitor_function(len(p.steps)), automaton, nominal.com_offset,
                          problem.replanning.detection_threshold)
    for state in states[:3]:
        monitor(state.t, state.q, state.v, detect=True)
    v_prev, dv_prev = (np.array(x) for x in monitor.previous)
    s = states[3]
    kicked = s.v.copy()
    kicked[0] += 1.0  # a jump the detector would see
    view = monitor(s.t, s.q, kicked, detect=False)
    assert not view.jumped
    np.testing.assert_array_equal(monitor.previous[0], v_prev)
    np.testing.assert_array_equal(monitor.previous[1], dv_prev)
    assert monitor(s.t, s.q, kicked, detect=True).jumped
