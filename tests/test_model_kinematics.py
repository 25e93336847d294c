"""Output map r(q) (Eq. 20), guard (Section 5.1) and inverse kinematics r⁻¹."""

from __future__ import annotations

import numpy as np
import pytest

from model_fixtures import biped, random_states, walking_outputs  # noqa: F401 - fixture
from phasewalk.exceptions import PhasewalkError, UnreachableError
from phasewalk.model import PITCH, ROLL, YAW, Biped, BipedFrame, leg_slice
from phasewalk.problem import Stance

STANCES = [Stance.LEFT, Stance.RIGHT]


def _mirror(p: np.ndarray, pd: np.ndarray, ankle: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Reflect left-stance outputs through the sagittal plane (y → −y, roll and yaw flip)."""
    flip = np.array([1, -1, 1, -1, 1, -1, 1, -1, 1], dtype=float)
    return p * flip, pd * flip, ankle * np.array([1.0, -1.0, 1.0])


def _samples(stance: Stance, n: int = 60) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    samples = walking_outputs(n)
    return samples if stance is Stance.LEFT else [_mirror(*s) for s in samples]


@pytest.mark.parametrize("stance", STANCES)
def test_output_map_components(biped: Biped, stance: Stance) -> None:
    """r = (hip position, roll, pitch, yaw, swing ankle) and J_r = ∂r/∂q (FD to 1e-7)."""
    fn = biped.output_map(stance)
    swing = biped.frame_kinematics(BipedFrame.ankle(stance.other))
    for q, v in random_states(biped, n=10):
        r, jac, _ = (np.array(x) for x in fn(q, v))
        r = r.ravel()
        np.testing.assert_allclose(r[0:3], q[0:3], atol=1e-14)
        np.testing.assert_allclose(r[3:6], q[[ROLL, PITCH, YAW]], atol=1e-14)
        np.testing.assert_allclose(r[6:9], np.array(swing(q, v)[0]).ravel(), atol=1e-14)
        eps = 1e-6
        fd = np.column_stack([(np.array(fn(q + eps * e, v)[0]) - np.array(fn(q - eps * e, v)[0]))
                              .ravel() / (2 * eps) for e in np.eye(12)])
        assert np.abs(fd - jac).max() < 1e-7


@pytest.mark.parametrize("stance", STANCES)
def test_output_jdot_v_matches_finite_differences(biped: Biped, stance: Stance) -> None:
    """J̇_r v equals the central difference of J_r(q) v along q̇ = v (to 1e-6)."""
    fn = biped.output_map(stance)
    eps = 1e-6
    for q, v in random_states(biped, n=10):
        fd = (np.array(fn(q + eps * v, v)[1]) - np.array(fn(q - eps * v, v)[1])) @ v / (2 * eps)
        assert np.abs(fd - np.array(fn(q, v)[2]).ravel()).max() < 1e-6


@pytest.mark.parametrize("stance", STANCES)
def test_guard_is_swing_height_and_vertical_velocity(biped: Biped, stance: Stance) -> None:
    """The guard returns swing-ankle height above the terrain and its vertical velocity."""
    guard = biped.guard(stance)
    swing = biped.frame_kinematics(BipedFrame.ankle(stance.other))
    for q, v in random_states(biped, n=10):
        pos, _, jac, _ = (np.array(x) for x in swing(q, v))
        height, vz = (float(x) for x in guard(q, v, 0.07))
        assert height == pytest.approx(pos[2, 0] - 0.07, abs=1e-14)
        assert vz == pytest.approx(float(jac[2] @ v), abs=1e-13)


@pytest.mark.parametrize("stance", STANCES)
def test_ik_round_trip(biped: Biped, stance: Stance) -> None:
    """r(r⁻¹(p)) = p, J_r v = ṗ, the stance ankle stays put and still, to 1e-10."""
    out = biped.output_map(stance)
    foot = biped.stance_constraint(stance)
    ankle_fk = biped.frame_kinematics(BipedFrame.ankle(stance))
    for p, pd, ankle in _samples(stance):
        q, v = biped.solve_inverse_kinematics(stance, p, pd, ankle)
        r, jac, _ = (np.array(x) for x in out(q, v))
        assert np.abs(r.ravel() - p).max() < 1e-10
        assert np.abs(jac @ v - pd).max() < 1e-10
        assert np.abs(np.array(ankle_fk(q, v)[0]).ravel() - ankle).max() < 1e-10
        assert np.abs(np.array(foot(q, v)[0]) @ v).max() < 1e-10


def test_leg_ik_recovers_joint_angles(biped: Biped) -> None:
    """Leg IK of an ankle point below the hip returns the joint angles (to 1e-10)."""
    rng = np.random.default_rng(3)
    for side in STANCES:
        ik = biped.leg_inverse_kinematics(side)
        fk = biped.frame_kinematics(BipedFrame.ankle(side))
        legs = leg_slice(side)
        for _ in range(30):
            q = np.concatenate([rng.uniform(-0.5, 0.5, 6), np.zeros(6)])
            q[legs] = rng.uniform([-0.55, -1.7, 0.2], [0.55, 1.1, 2.3])
            if -0.35 * np.cos(q[legs][1]) - 0.35 * np.cos(q[legs][1] + q[legs][2]) > -0.05:
                continue  # the IK's branch is the walking one: ankle below the hip roll axis
            ankle = np.array(fk(q, np.zeros(12))[0]).ravel()
            angles = np.array(ik(q[0:3], q[[ROLL, PITCH, YAW]], ankle)[0]).ravel()
            assert np.abs(angles - q[legs]).max() < 1e-10


def test_unreachable_beyond_leg_length(biped: Biped) -> None:
    """A swing target farther than 0.7 m from its hip joint raises UnreachableError."""
    p = np.array([0.0, 0.0, 0.6, 0.0, 0.0, 0.0, 0.5, -0.1, 0.0])
    with pytest.raises(UnreachableError, match="right ankle target .* beyond the leg length"):
        biped.solve_inverse_kinematics(Stance.LEFT, p, np.zeros(9), np.array([0.0, 0.1, 0.0]))


def test_unreachable_joint_limit(biped: Biped) -> None:
    """A swing ankle far to the side needs hip roll beyond 0.6 rad: UnreachableError."""
    p = np.array([0.0, 0.0, 0.6, 0.0, 0.0, 0.0, 0.0, -0.5, 0.25])
    with pytest.raises(PhasewalkError, match=r"right_hip_roll = -0\.\d+ rad: outside its limits"):
        biped.solve_inverse_kinematics(Stance.LEFT, p, np.zeros(9), np.array([0.0, 0.1, 0.0]))


def test_unreachable_straight_knee(biped: Biped) -> None:
    """A stance ankle exactly 0.7 m below the hip joint is singular: UnreachableError."""
    p = np.array([0.0, 0.0, 0.7, 0.0, 0.0, 0.0, 0.1, -0.1, 0.1])
    with pytest.raises(UnreachableError, match="left leg is singular"):
        biped.solve_inverse_kinematics(Stance.LEFT, p, np.zeros(9), np.array([0.0, 0.1, 0.0]))
