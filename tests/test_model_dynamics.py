"""Symbolic M(q), h(q, v), frame kinematics and CoM against Pinocchio's numeric algorithms."""

from __future__ import annotations

from pathlib import Path

import casadi as ca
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
    assert b.mass == pytest.approx(38.6, abs=1e-12)  # 38 kg + two 0.3 kg feet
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


def _mixed_model() -> pin.Model:
    """A chain with every supported joint type, offset composite sub-joints and a branch."""
    rng = np.random.default_rng(5)

    def place() -> pin.SE3:
        return pin.SE3(pin.rpy.rpyToMatrix(*rng.uniform(-1, 1, 3)), rng.uniform(-0.3, 0.3, 3))

    def inertia() -> pin.Inertia:
        return pin.Inertia(rng.uniform(0.5, 3.0), rng.uniform(-0.1, 0.1, 3),
                           np.diag(rng.uniform(0.01, 0.1, 3)))

    model = pin.Model()
    base = pin.JointModelComposite()
    base.addJoint(pin.JointModelPX(), place())
    base.addJoint(pin.JointModelPrismaticUnaligned(np.array([0.3, 0.4, 0.866])), place())
    base.addJoint(pin.JointModelRZ(), place())
    base.addJoint(pin.JointModelRevoluteUnaligned(np.array([0.6, 0.0, 0.8])), place())
    parent = 0
    for k, joint in enumerate([base, pin.JointModelRX(), pin.JointModelRY(), pin.JointModelPZ()]):
        parent = model.addJoint(parent, joint, place(), f"j{k}")
        model.appendBodyToJoint(parent, inertia(), pin.SE3.Identity())
    branch = model.addJoint(1, pin.JointModelRZ(), place(), "branch")
    model.appendBodyToJoint(branch, inertia(), pin.SE3.Identity())
    model.addFrame(pin.Frame("tip", parent, place(), pin.FrameType.OP_FRAME))
    return model


def test_spatial_source_on_every_supported_joint_type() -> None:
    """M, h and a frame Jacobian match Pinocchio on a model mixing all supported joint types."""
    model = _mixed_model()
    src = make_source(model, SourceKind.SPATIAL_ALGEBRA)
    q, v = ca.SX.sym("q", model.nv), ca.SX.sym("v", model.nv)
    fid = model.getFrameId("tip")
    fn = ca.Function("f", [q, v], [src.mass_matrix(q), src.nonlinear_effects(q, v),
                                   src.frame_jacobian(q, fid), src.frame_pose(q, fid)[1]])
    data = model.createData()
    rng = np.random.default_rng(6)
    for _ in range(20):
        qq, vv = rng.uniform(-1, 1, model.nq), rng.uniform(-1, 1, model.nv)
        m, h, jac, pos = (np.array(x) for x in fn(qq, vv))
        ref = pin.crba(model, data, qq)
        assert np.abs(m - (np.triu(ref) + np.triu(ref, 1).T)).max() < TOL
        assert np.abs(h.ravel() - pin.nonLinearEffects(model, data, qq, vv)).max() < TOL
        pin.computeJointJacobians(model, data, qq)
        pin.updateFramePlacements(model, data)
        assert np.abs(jac - pin.getFrameJacobian(model, data, fid,
                                                 pin.LOCAL_WORLD_ALIGNED)).max() < TOL
        assert np.abs(pos.ravel() - data.oMf[fid].translation).max() < TOL
