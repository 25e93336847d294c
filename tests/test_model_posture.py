"""The CoM offset of the nominal posture (model/posture.py) against Pinocchio's numeric CoM."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from phasewalk.exceptions import UnreachableError
from phasewalk.model import BipedFrame, load_biped
from phasewalk.model.posture import com_offset, nominal_posture
from phasewalk.planner import plan
from phasewalk.problem import Stance
from phasewalk.trajectory import generate


@pytest.fixture(scope="module")
def biped():
    """The bundled biped."""
    return load_biped()


@pytest.mark.parametrize("height", [0.45, 0.49, 0.52])
def test_offset_is_pinocchios_com_minus_hip(biped, height: float) -> None:
    """δ = pin.centerOfMass − hip frame (1e-12), the CoM ``height`` above the ground (1e-9),
    both ankles on the ground under the hip joints, δ_y = 0 by symmetry."""
    delta = com_offset(biped, height)
    q = nominal_posture(biped, height - delta[2])
    data = biped.model.createData()
    com = pin.centerOfMass(biped.model, data, q)
    pin.framesForwardKinematics(biped.model, data, q)
    hip = data.oMf[biped.frame_id(BipedFrame.HIP)].translation
    np.testing.assert_allclose(delta, com - hip, atol=1e-12)
    assert com[2] == pytest.approx(height, abs=1e-9)
    for side in (Stance.LEFT, Stance.RIGHT):
        ankle = data.oMf[biped.frame_id(BipedFrame.ankle(side))].translation
        assert abs(ankle[2]) < 1e-9
    assert abs(delta[1]) < 1e-12
    # 18 of the 38 kg hang in the legs, bent forward at the knee: the CoM is below and ahead
    assert delta[2] < -0.05 and delta[0] > 0.0


def test_out_of_reach_height_is_an_unreachable_error(biped) -> None:
    """No posture has its CoM 0.8 m up (legs 0.7 m): UnreachableError naming the height."""
    with pytest.raises(UnreachableError, match=r"CoM 0\.8 m"):
        com_offset(biped, 0.8)


def test_walk_com_follows_the_plan(biped, uneven_problem) -> None:
    """Along the nominal uneven walk (IK of the hip references p_CoM − δ) the whole-body CoM
    follows the plan's CoM to < 3 cm RMS and < 6 cm at worst per axis, where the hip alone is
    δ ≈ (4.5, 0, −10.5) cm away: the constant offset carries the mass distribution. Measured
    1.6/0.7/2.5 cm RMS, 3.1/1.2/5.5 cm worst: the swing leg's motion, larger since issue 13's
    sole-corner clearance lifts the 0.2 m sole over the risers early in the swing (before it:
    1.3/0.7/1.8 cm RMS, 2.7/1.1/3.4 cm worst, bounds 2 and 4 cm)."""
    nom = generate(plan(uneven_problem), biped, uneven_problem.trajectory)
    com = biped.center_of_mass()
    dev = []
    for t in np.linspace(nom.plan.t_start, nom.plan.t_end - 1e-3, 80):
        p, dp, _ = nom.at(t)
        rec = nom.step_at(t)
        q, _ = biped.solve_inverse_kinematics(rec.stance, p, dp, rec.stance_ankle)
        dev.append(np.array(com(q)).ravel() - np.array(nom.plan.com_at(t)[0]).ravel())
    dev = np.array(dev)
    assert np.all(np.sqrt(np.mean(dev**2, axis=0)) < 0.03)
    assert np.all(np.abs(dev).max(axis=0) < 0.06)
    assert np.linalg.norm(nom.com_offset) > 0.1
