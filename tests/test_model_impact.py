"""The impact map Δ_f of Eq. 11 against physics and Pinocchio's impulseDynamics."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from model_fixtures import biped, pin_mass_matrix, random_states  # noqa: F401 - fixture
from phasewalk.model import Biped, BipedFrame
from phasewalk.model.impact import pinocchio_impact
from phasewalk.problem import Stance

STANCES = [Stance.LEFT, Stance.RIGHT]


@pytest.mark.parametrize("landing", STANCES)
def test_landing_ankle_stops(biped: Biped, landing: Stance) -> None:
    """After the impact the landing ankle's velocity is zero (to 1e-10 m/s)."""
    fn = biped.impact_map(landing)
    ankle = biped.frame_kinematics(BipedFrame.ankle(landing))
    for q, v in random_states(biped):
        v_plus = np.array(fn(q, v)[0]).ravel()
        assert np.abs(np.array(ankle(q, v_plus)[2])[:3] @ v_plus).max() < 1e-10


@pytest.mark.parametrize("landing", STANCES)
def test_angular_momentum_about_landing_point_conserved(biped: Biped, landing: Stance) -> None:
    """Whole-body angular momentum about the landing point is unchanged (to 1e-9 kg·m²/s)."""
    fn = biped.impact_map(landing)
    fid = biped.frame_id(BipedFrame.ankle(landing))
    model, data = biped.model, biped.model.createData()

    def momentum(q: np.ndarray, v: np.ndarray) -> np.ndarray:
        h = pin.computeCentroidalMomentum(model, data, q, v)
        pin.framesForwardKinematics(model, data, q)
        lever = data.com[0] - data.oMf[fid].translation
        return h.angular + np.cross(lever, h.linear)

    for q, v in random_states(biped):
        v_plus = np.array(fn(q, v)[0]).ravel()
        assert np.abs(momentum(q, v_plus) - momentum(q, v)).max() < 1e-9


@pytest.mark.parametrize("landing", STANCES)
def test_kinetic_energy_does_not_increase(biped: Biped, landing: Stance) -> None:
    """½ v⁺ᵀ M v⁺ ≤ ½ v⁻ᵀ M v⁻ for a plastic impact (to 1e-12 J)."""
    fn = biped.impact_map(landing)
    for q, v in random_states(biped):
        mass = pin_mass_matrix(biped, q)
        v_plus = np.array(fn(q, v)[0]).ravel()
        assert v_plus @ mass @ v_plus <= v @ mass @ v + 2e-12


@pytest.mark.parametrize("landing", STANCES)
def test_matches_pinocchio_impulse_dynamics(biped: Biped, landing: Stance) -> None:
    """v⁺ and the impulse equal pin.impulseDynamics at 50 random states (to 1e-9)."""
    fn = biped.impact_map(landing)
    for q, v in random_states(biped):
        v_plus, impulse = (np.array(x).ravel() for x in fn(q, v))
        ref_v, ref_impulse = pinocchio_impact(biped, landing, q, v)
        assert np.abs(v_plus - ref_v).max() < 1e-9
        assert np.abs(impulse - ref_impulse).max() < 1e-9


def test_impulse_is_the_momentum_jump(biped: Biped) -> None:
    """M (v⁺ − v⁻) = Jᵀ Λ: the impulse acts only through the landing ankle (to 1e-9)."""
    fn = biped.impact_map(Stance.RIGHT)
    ankle = biped.frame_kinematics(BipedFrame.RIGHT_ANKLE)
    for q, v in random_states(biped, n=10):
        v_plus, impulse = (np.array(x).ravel() for x in fn(q, v))
        jac = np.array(ankle(q, v)[2])[:3]
        assert np.abs(pin_mass_matrix(biped, q) @ (v_plus - v) - jac.T @ impulse).max() < 1e-9
