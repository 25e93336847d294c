"""Physical checks of a touchdown impact (model/impact_checks.py) against physical facts.

References: the Delassus operator G = J M⁻¹ Jᵀ from Pinocchio's numeric CRBA and Jacobians —
positive definite, so a plastic impact's impulse Λ = G⁻¹(−J v⁻) does positive work against
the approach velocity: a foot arriving straight down is pushed, one arriving upwards would
have to be pulled — and the trailing ankle's velocity J_old v⁺ computed with Pinocchio.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from model_fixtures import biped, pin_mass_matrix, random_states  # noqa: F401 - fixture

from phasewalk.exceptions import ModelError
from phasewalk.model import Biped, BipedFrame
from phasewalk.model.impact import pinocchio_impact
from phasewalk.model.impact_checks import check_impact
from phasewalk.problem import Stance

MU = 0.8


def _jacobian(biped: Biped, side: Stance, q: np.ndarray) -> np.ndarray:
    model, data = biped.model, biped.model.createData()
    fid = biped.frame_id(BipedFrame.ankle(side))
    return pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)[:3, :]


def _approach(biped: Biped, landing: Stance, q: np.ndarray, landing_vel, trailing_vel):
    """v⁻ with the two ankles at the given velocities (least-norm joint velocities)."""
    jac = np.vstack([_jacobian(biped, landing, q), _jacobian(biped, landing.other, q)])
    return np.linalg.pinv(jac) @ np.r_[landing_vel, trailing_vel]


@pytest.mark.parametrize("landing", [Stance.LEFT, Stance.RIGHT])
def test_impulse_direction_and_cone_follow_the_delassus_operator(biped: Biped,
                                                                  landing: Stance) -> None:
    """Straight down: pushes and inside the cone; straight up: the check says the ground pulls;
    mostly sideways: outside the friction cone, with the ratio of G⁻¹(−J v⁻) (1e-8)."""
    for q, _ in random_states(biped, n=8):
        jac = _jacobian(biped, landing, q)
        delassus = jac @ np.linalg.solve(pin_mass_matrix(biped, q), jac.T)
        for vel, pushes, in_cone in (((0, 0, -0.5), True, None), ((0, 0, 0.5), False, None),
                                     ((0.5, 0.0, -0.01), None, False)):
            v_minus = _approach(biped, landing, q, vel, (0, 0, 0))
            v_plus, impulse = pinocchio_impact(biped, landing, q, v_minus)
            ref = np.linalg.solve(delassus, -jac @ v_minus)
            np.testing.assert_allclose(impulse, ref, atol=1e-8 * max(1, np.abs(ref).max()))
            c = check_impact(biped, landing, q, v_plus, impulse, MU)
            assert c.normal_impulse == pytest.approx(ref[2], abs=1e-8)
            assert c.tangential_impulse == pytest.approx(np.linalg.norm(ref[:2]), abs=1e-8)
            keys = [k for k, _, _ in c.violations()]
            assert c.pushes is bool(ref[2] > 0) and ("impulse_normal" in keys) is bool(ref[2] < 0)
            if pushes is not None:  # Λ·(−J v⁻) = Λᵀ G Λ > 0 with −J v⁻ vertical
                assert c.pushes is pushes
            if in_cone is not None:
                assert c.in_friction_cone is in_cone and ("impulse_friction" in keys) is True
            if pushes and vel[:2] == (0, 0):
                # vertical approach: the cone holds iff |Λ_t| ≤ μ Λ_n, recomputed here
                assert c.in_friction_cone is bool(np.linalg.norm(ref[:2]) <= MU * ref[2])


@pytest.mark.parametrize("landing", [Stance.LEFT, Stance.RIGHT])
def test_trailing_foot_lift_off_is_its_post_impact_velocity(biped: Biped,
                                                            landing: Stance) -> None:
    """The old stance ankle's normal velocity after the impact is J_old v⁺ (1e-10); moving
    down into the impact it keeps moving down (no lift-off, reported), moving up it lifts."""
    for q, _ in random_states(biped, n=8):
        for trailing, lifts in (((0, 0, -0.3), False), ((0, 0, 0.3), True)):
            v_minus = _approach(biped, landing, q, (0, 0, -0.5), trailing)
            v_plus, impulse = pinocchio_impact(biped, landing, q, v_minus)
            ref = (_jacobian(biped, landing.other, q) @ v_plus)[2]
            c = check_impact(biped, landing, q, v_plus, impulse, MU)
            assert c.trailing_velocity == pytest.approx(ref, abs=1e-10)
            assert bool(ref >= 0) is lifts  # the impact does not reverse it (measured)
            assert c.lifts_off is lifts
            assert ("trailing_velocity" in [k for k, _, _ in c.violations()]) is not lifts


def test_bad_arguments_name_the_field(biped: Biped) -> None:
    """Bad friction, normal or impulse raise a ModelError naming it."""
    q, v = random_states(biped, n=1)[0]
    with pytest.raises(ModelError, match="friction"):
        check_impact(biped, Stance.LEFT, q, v, np.ones(3), 0.0)
    with pytest.raises(ModelError, match="normal"):
        check_impact(biped, Stance.LEFT, q, v, np.ones(3), MU, normal=(0, 0, 0))
    with pytest.raises(ModelError, match="impulse"):
        check_impact(biped, Stance.LEFT, q, v, np.ones(2), MU)
