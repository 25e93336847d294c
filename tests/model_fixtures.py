"""Shared fixtures and numeric references for the tests of :mod:`phasewalk.model`."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from phasewalk.model import Biped, SourceKind, available_sources, load_biped

N_STATES = 50
SEED = 20240607

SOURCES = [
    pytest.param(SourceKind.SPATIAL_ALGEBRA, id="spatial_algebra"),
    pytest.param(SourceKind.PINOCCHIO_CASADI, id="pinocchio_casadi", marks=pytest.mark.skipif(
        SourceKind.PINOCCHIO_CASADI not in available_sources(),
        reason="pinocchio.casadi is not importable (the PyPI pin wheels are built without it)")),
]


@pytest.fixture(scope="module")
def biped() -> Biped:
    """The bundled biped with the preferred symbolic source."""
    return load_biped()


def random_states(biped: Biped, n: int = N_STATES, seed: int = SEED
                  ) -> list[tuple[np.ndarray, np.ndarray]]:
    """Seeded random (q, v): base anywhere within ±1 m / ±1 rad, legs within joint limits."""
    rng = np.random.default_rng(seed)
    lower = np.concatenate([-np.ones(6), biped.joint_lower])
    upper = np.concatenate([np.ones(6), biped.joint_upper])
    return [(rng.uniform(lower, upper), rng.uniform(-2.0, 2.0, 12)) for _ in range(n)]


def pin_mass_matrix(biped: Biped, q: np.ndarray) -> np.ndarray:
    """Pinocchio's numeric CRBA, mirrored to a full symmetric matrix."""
    m = pin.crba(biped.model, biped.model.createData(), q)
    return np.triu(m) + np.triu(m, 1).T


def pin_frame(biped: Biped, frame_id: int, q: np.ndarray, v: np.ndarray
              ) -> tuple[pin.SE3, np.ndarray, np.ndarray]:
    """Numeric frame placement, LOCAL_WORLD_ALIGNED Jacobian and classical drift acceleration."""
    model = biped.model
    data = model.createData()
    pin.forwardKinematics(model, data, q, v, np.zeros(model.nv))
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    jac = pin.getFrameJacobian(model, data, frame_id, pin.LOCAL_WORLD_ALIGNED)
    acc = pin.getFrameClassicalAcceleration(model, data, frame_id, pin.LOCAL_WORLD_ALIGNED)
    return data.oMf[frame_id].copy(), jac, np.concatenate([acc.linear, acc.angular])


def walking_outputs(n: int, seed: int = SEED, stance_y: float = 0.1
                    ) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Seeded plausible single-support outputs (p, ṗ, stance ankle) for a left stance foot.

    The hip is 0.55–0.66 m above the stance ankle and within ±0.15 m of it sagittally, the
    trunk within ±0.15 rad, the swing ankle up to 0.3 m ahead or behind and 0–0.12 m high.
    """
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        ankle = np.array([rng.uniform(-1.0, 1.0), stance_y + rng.uniform(-0.03, 0.03),
                          rng.uniform(-0.1, 0.1)])
        hip = ankle + np.array([rng.uniform(-0.15, 0.15), -stance_y + rng.uniform(-0.04, 0.04),
                                rng.uniform(0.55, 0.66)])
        trunk = rng.uniform(-0.15, 0.15, 3)
        swing = np.array([hip[0] + rng.uniform(-0.3, 0.3),
                          hip[1] - stance_y + rng.uniform(-0.03, 0.03),
                          ankle[2] + rng.uniform(0.0, 0.12)])
        p = np.concatenate([hip, trunk, swing])
        out.append((p, rng.uniform(-0.5, 0.5, 9), ankle))
    return out
