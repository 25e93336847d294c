"""The simulator's stance dynamics: energy conservation, contact force, touchdown location."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from phasewalk.control import QPSolution
from phasewalk.model import Biped, load_biped
from phasewalk.planner import Plan, plan
from phasewalk.problem import InitialError, Problem, Simulation, Stance
from phasewalk.sim import EventKind, StanceDynamics, simulate

STANCE_ANKLE = np.array([0.0, 0.1, 0.0])
POSTURE = np.array([0.0, 0.0, 0.62, 0.0, 0.0, 0.0, 0.05, -0.1, 0.03])
"""Hip 0.62 m over the left ankle, upright trunk, right ankle 3 cm above the ground."""


@pytest.fixture(scope="module")
def robot() -> Biped:
    """The bundled biped."""
    return load_biped()


def _moving_state(biped: Biped, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The posture with a random velocity that keeps the stance ankle still."""
    q, _ = biped.solve_inverse_kinematics(Stance.LEFT, POSTURE, np.zeros(9), STANCE_ANKLE)
    jp = np.asarray(biped.stance_constraint(Stance.LEFT)(q, np.zeros(12))[0])
    null = np.linalg.svd(jp)[2][3:].T
    v = null @ np.random.default_rng(seed).uniform(-0.5, 0.5, 9)
    return q, v


def _energy_drift(biped: Biped, step: float, horizon: float = 0.12) -> float:
    dyn = StanceDynamics(biped)
    q, v = _moving_state(biped)
    dyn.set_stance(Stance.LEFT, STANCE_ANKLE)
    e0 = dyn.energy(q, v)
    worst = 0.0
    for _ in range(round(horizon / step)):
        q, v, _ = dyn.rk4(q, v, np.zeros(6), np.zeros(3), step)
        worst = max(worst, abs(dyn.energy(q, v) - e0))
    return worst


def test_passive_energy_drift_scales_like_rk4(robot: Biped) -> None:
    """With zero torques energy is conserved; halving the step cuts the drift ≥ 8× (RK4: 16×)."""
    coarse, fine = _energy_drift(robot, 2e-3), _energy_drift(robot, 1e-3)
    assert fine < 1e-6
    assert coarse / fine > 8.0


def test_contact_force_matches_constrained_dynamics(robot: Biped) -> None:
    """The simulator's (v̇, f) equal the symbolic stance_dynamics Function (1e-9)."""
    dyn = StanceDynamics(robot)
    dyn.set_stance(Stance.LEFT, STANCE_ANKLE)
    rng = np.random.default_rng(1)
    for seed in range(5):
        q, v = _moving_state(robot, seed)
        tau, tau_ankle = rng.uniform(-50, 50, 6), rng.uniform(-10, 10, 3)
        vdot, force = dyn(q, v, tau, tau_ankle)
        ref_vdot, ref_force = (np.asarray(x).ravel() for x in
                               robot.stance_dynamics(Stance.LEFT)(q, v, tau, tau_ankle))
        assert np.abs(force - ref_force).max() < 1e-9 * max(1.0, np.abs(ref_force).max())
        assert np.abs(vdot - ref_vdot).max() < 1e-9 * max(1.0, np.abs(ref_vdot).max())


class _Passive:
    """Zero torques (the controller switched off)."""

    def __call__(self, stance: Stance, q: np.ndarray, v: np.ndarray, p: np.ndarray,
                 dp: np.ndarray, ddp: np.ndarray) -> QPSolution:
        return QPSolution(np.zeros(24), np.zeros(9), np.zeros(9), 0.0,
                          np.zeros(6, dtype=bool), 0)


def _posture_reference() -> ca.Function:
    t = ca.SX.sym("t")
    return ca.Function("posture", [t], [ca.DM(POSTURE), ca.DM.zeros(9), ca.DM.zeros(9)],
                       ["t"], ["p", "dp", "ddp"])


def _touchdown_time(problem: Problem, nominal: Plan, biped: Biped, step: float) -> float:
    prob = problem.replace(initial_error=InitialError(),
                           simulation=Simulation(sim_step=step, control_period=1e-3))
    res = simulate(prob, _posture_reference(), plan=nominal, biped=biped,
                   controller=_Passive(), duration=0.3)
    touch = res.events_of(EventKind.TOUCHDOWN)
    assert touch, res.outcome
    return touch[0].time


def test_touchdown_time_converges_with_step(robot: Biped, flat_problem: Problem) -> None:
    """A passive fall's touchdown instant converges as sim_step halves (to < 1e-6 s)."""
    nominal = plan(flat_problem)
    times = [_touchdown_time(flat_problem, nominal, robot, h) for h in (1e-3, 5e-4, 2.5e-4)]
    d1, d2 = abs(times[0] - times[1]), abs(times[1] - times[2])
    assert d2 <= d1 + 1e-7
    assert d2 < 1e-6
    assert 0.0 < times[-1] < 0.3
