"""Stance-constrained dynamics and the decoupling matrix of Section 5.2."""

from __future__ import annotations

import numpy as np
import pytest

from model_fixtures import biped, random_states, walking_outputs  # noqa: F401 - fixture
from phasewalk.model import Biped
from phasewalk.model.contact import pinocchio_stance_dynamics
from phasewalk.problem import Stance

STANCES = [Stance.LEFT, Stance.RIGHT]
SIGMA_MIN = 1e-2
"""Lower bound on σ_min(D) over sampled walking configurations [(m/s²)/(N·m)]."""


def _torques(seed: int, n: int) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    return [(rng.uniform(-100, 100, 6), rng.uniform(-30, 30, 3)) for _ in range(n)]


@pytest.mark.parametrize("stance", STANCES)
def test_stance_dynamics_match_pinocchio(biped: Biped, stance: Stance) -> None:
    """Symbolic (v̇, f) equal the Pinocchio-numeric KKT solution at 50 states (to 1e-9)."""
    fn = biped.stance_dynamics(stance)
    for (q, v), (tau, tau_ankle) in zip(random_states(biped), _torques(1, 50), strict=True):
        vdot, force = (np.array(x).ravel() for x in fn(q, v, tau, tau_ankle))
        ref_vdot, ref_force = pinocchio_stance_dynamics(biped, stance, q, v, tau, tau_ankle)
        assert np.abs(vdot - ref_vdot).max() < 1e-9 * max(1.0, np.abs(ref_vdot).max())
        assert np.abs(force - ref_force).max() < 1e-9 * max(1.0, np.abs(ref_force).max())


@pytest.mark.parametrize("stance", STANCES)
def test_stance_ankle_does_not_accelerate(biped: Biped, stance: Stance) -> None:
    """J_p v̇ + J̇_p v = 0 under the stance dynamics (to 1e-9 m/s²)."""
    fn = biped.stance_dynamics(stance)
    constraint = biped.stance_constraint(stance)
    for (q, v), (tau, tau_ankle) in zip(random_states(biped, n=10), _torques(2, 10), strict=True):
        vdot = np.array(fn(q, v, tau, tau_ankle)[0]).ravel()
        jp, jdv, _ = (np.array(x) for x in constraint(q, v))
        assert np.abs(jp @ vdot + jdv.ravel()).max() < 1e-9


@pytest.mark.parametrize("stance", STANCES)
def test_decoupling_predicts_output_accelerations(biped: Biped, stance: Stance) -> None:
    """D u + drift = J_r v̇ + J̇_r v of the stance dynamics (to 1e-9)."""
    dyn, dec = biped.stance_dynamics(stance), biped.decoupling(stance)
    out = biped.output_map(stance)
    for (q, v), (tau, tau_ankle) in zip(random_states(biped, n=10), _torques(3, 10), strict=True):
        vdot = np.array(dyn(q, v, tau, tau_ankle)[0]).ravel()
        _, jr, jdr = (np.array(x) for x in out(q, v))
        d, drift = (np.array(x) for x in dec(q, v))
        predicted = d @ np.concatenate([tau, tau_ankle]) + drift.ravel()
        assert np.abs(predicted - (jr @ vdot + jdr.ravel())).max() < 1e-9 * max(
            1.0, np.abs(predicted).max())


def test_decoupling_invertible_over_walking_workspace(biped: Biped) -> None:
    """σ_min(D) > 1e-2 at 100 walking configurations from IK of plausible outputs."""
    dec = biped.decoupling(Stance.LEFT)
    smallest = np.inf
    for p, pd, ankle in walking_outputs(100, seed=11):
        q, v = biped.solve_inverse_kinematics(Stance.LEFT, p, pd, ankle)
        d = np.array(dec(q, v)[0])
        smallest = min(smallest, np.linalg.svd(d, compute_uv=False)[-1])
    assert smallest > SIGMA_MIN
