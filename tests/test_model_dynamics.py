"""Symbolic M(q), h(q, v), frame kinematics and CoM against Pinocchio's numeric algorithms."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from model_fixtures import SOURCES, pin_frame, pin_mass_matrix, random_states
from phasewalk.exceptions import ModelError, PhasewalkError
from phasewalk.model import BipedFrame, SourceKind, available_sources, load_biped, make_source

TOL = 1e-9


@pytest.mark.parametrize("source", SOURCES)
def test_mass_matrix_matches_crba(source: SourceKind) -> None:
    """M(q) equals pin.crba at 50 random configurations to 1e-9."""
    b = load_biped(source=source)
    fn = b.mass_matrix()
    for q, _ in random_states(b):
        assert np.abs(np.array(fn(q)) - pin_mass_matrix(b, q)).max() < TOL


@pytest.mark.parametrize("source", SOURCES)
def test_nonlinear_effects_match(source: SourceKind) -> None:
    """h(q, v) equals pin.nonLinearEffects at 50 random states to 1e-9."""
    b = load_biped(source=source)
    fn = b.nonlinear_effects()
    data = b.model.createData()
    for q, v in random_states(b):
        ref = pin.nonLinearEffects(b.model, data, q, v)
        assert np.abs(np.array(fn(q, v)).ravel() - ref).max() < TOL


@pytest.mark.parametrize("source", SOURCES)
@pytest.mark.parametrize("frame", list(BipedFrame))
def test_frame_kinematics_match(source: SourceKind, frame: BipedFrame) -> None:
    """Frame placement, Jacobian and J̇v equal Pinocchio's numeric values to 1e-9."""
    b = load_biped(source=source)
    fn = b.frame_kinematics(frame)
    fid = b.frame_id(frame)
    for q, v in random_states(b):
        placement, jac, drift = pin_frame(b, fid, q, v)
        pos, rot, j, jdv = (np.array(x) for x in fn(q, v))
        assert np.abs(pos.ravel() - placement.translation).max() < TOL
        assert np.abs(rot - placement.rotation).max() < TOL
        assert np.abs(j - jac).max() < TOL
        assert np.abs(jdv.ravel() - drift).max() < TOL


@pytest.mark.parametrize("source", SOURCES)
def test_center_of_mass_matches(source: SourceKind) -> None:
    """The CoM equals pin.centerOfMass at 50 random configurations to 1e-9."""
    b = load_biped(source=source)
    fn = b.center_of_mass()
    data = b.model.createData()
    for q, _ in random_states(b):
        assert np.abs(np.array(fn(q)).ravel() - pin.centerOfMass(b.model, data, q)).max() < TOL


def test_jdot_v_matches_finite_differences() -> None:
    """J̇v of each ankle equals the central difference of J(q)v along q̇ = v (to 1e-6)."""
    b = load_biped()
    eps = 1e-6
    for frame in (BipedFrame.LEFT_ANKLE, BipedFrame.RIGHT_ANKLE):
        fn = b.frame_kinematics(frame)
        for q, v in random_states(b, n=10):
            jp = np.array(fn(q + eps * v, v)[2]) @ v
            jm = np.array(fn(q - eps * v, v)[2]) @ v
            assert np.abs((jp - jm) / (2 * eps) - np.array(fn(q, v)[3]).ravel()).max() < 1e-6


def test_mass_and_layout() -> None:
    """The biped weighs 38 kg and has the documented joint order and limits."""
    b = load_biped()
    assert b.mass == pytest.approx(38.0, abs=1e-12)
    names = [b.model.names[i] for i in range(2, b.model.njoints)]
    assert names == ["left_hip_roll", "left_hip_pitch", "left_knee",
                     "right_hip_roll", "right_hip_pitch", "right_knee"]
    np.testing.assert_allclose(b.joint_lower, [-0.6, -1.8, 0.0] * 2)
    np.testing.assert_allclose(b.joint_upper, [0.6, 1.2, 2.4] * 2)


def test_unsupported_joint_is_named() -> None:
    """A spherical joint raises ModelError naming the joint and its type."""
    model = pin.Model()
    model.addJoint(0, pin.JointModelSpherical(), pin.SE3.Identity(), "shoulder")
    with pytest.raises(PhasewalkError, match="'shoulder' has type JointModelSpherical"):
        make_source(model, SourceKind.SPATIAL_ALGEBRA)


def test_missing_urdf_raises(tmp_path: Path) -> None:
    """Loading a URDF that does not exist raises ModelError naming the file."""
    with pytest.raises(ModelError, match="does not exist"):
        load_biped(tmp_path / "nothing.urdf")


@pytest.mark.skipif(SourceKind.PINOCCHIO_CASADI in available_sources(),
                    reason="pinocchio.casadi is importable here")
def test_missing_pinocchio_casadi_is_reported() -> None:
    """Requesting pinocchio.casadi where it is absent raises ModelError saying so."""
    with pytest.raises(ModelError, match="pinocchio.casadi is not importable"):
        load_biped(source=SourceKind.PINOCCHIO_CASADI)
