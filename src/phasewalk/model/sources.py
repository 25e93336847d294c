"""Where the symbolic dynamics come from: ``pinocchio.casadi`` or the numeric model.

One small interface, :class:`DynamicsSource`, gives SX expressions of frame poses, frame
Jacobians, M(q), h(q, v) and the centre of mass; everything phasewalk builds on top
(:mod:`phasewalk.model.biped` and the output, contact, impact and IK modules) is written once
against it. :func:`make_source` picks the adapter: ``pinocchio.casadi`` whenever it is
importable, otherwise :class:`~phasewalk.model.spatial.SpatialAlgebraSource`.
"""

from __future__ import annotations

import enum
import importlib
import importlib.util
from typing import Protocol

import casadi as ca
import pinocchio as pin

from phasewalk.exceptions import ModelError
from phasewalk.model.spatial import SpatialAlgebraSource

__all__ = [
    "DynamicsSource",
    "PinocchioCasadiSource",
    "SourceKind",
    "available_sources",
    "make_source",
]


class SourceKind(enum.Enum):
    """The two origins of the symbolic dynamics."""

    PINOCCHIO_CASADI = "pinocchio_casadi"
    """Pinocchio's own CasADi interface (conda-forge builds)."""
    SPATIAL_ALGEBRA = "spatial_algebra"
    """phasewalk's SX spatial-algebra CRBA/RNEA from the numeric model (always available)."""


class DynamicsSource(Protocol):
    """Symbolic quantities of one robot model; q and v are SX column vectors of size nv."""

    name: str

    def frame_pose(self, q: ca.SX, frame_id: int) -> tuple[ca.SX, ca.SX]:
        """World rotation (3×3) and position (3) [m] of a Pinocchio frame."""
        ...

    def frame_jacobian(self, q: ca.SX, frame_id: int) -> ca.SX:
        """6×nv frame Jacobian in LOCAL_WORLD_ALIGNED: rows (ṗ [m/s], ω [rad/s])."""
        ...

    def mass_matrix(self, q: ca.SX) -> ca.SX:
        """Joint-space inertia matrix M(q) (symmetric, nv×nv)."""
        ...

    def nonlinear_effects(self, q: ca.SX, v: ca.SX) -> ca.SX:
        """Coriolis, centrifugal and gravity terms h(q, v) [N, N·m]."""
        ...

    def center_of_mass(self, q: ca.SX) -> ca.SX:
        """Whole-body centre of mass in the world frame [m]."""
        ...


def _pinocchio_casadi_available() -> bool:
    try:
        return importlib.util.find_spec("pinocchio.casadi") is not None
    except (ImportError, ValueError):
        return False


class PinocchioCasadiSource:
    """Adapter over ``pinocchio.casadi`` (Pinocchio's algorithms templated on casadi.SX).

    Args:
        model: The numeric model, cast to SX scalars.

    Raises:
        ModelError: If ``pinocchio.casadi`` cannot be imported.
    """

    name = "pinocchio_casadi"

    def __init__(self, model: pin.Model) -> None:
        try:
            self._cpin = importlib.import_module("pinocchio.casadi")
        except ImportError as e:
            raise ModelError(f"pinocchio.casadi is not importable ({e}); the pin wheels are "
                             "built without it: use SourceKind.SPATIAL_ALGEBRA") from None
        self._model = self._cpin.Model(model)
        self._data = self._model.createData()

    def frame_pose(self, q: ca.SX, frame_id: int) -> tuple[ca.SX, ca.SX]:
        """World rotation (3×3) and position (3) [m] of a Pinocchio frame."""
        self._cpin.framesForwardKinematics(self._model, self._data, q)
        placement = self._data.oMf[frame_id]
        return ca.SX(placement.rotation), ca.SX(placement.translation)

    def frame_jacobian(self, q: ca.SX, frame_id: int) -> ca.SX:
        """6×nv frame Jacobian in LOCAL_WORLD_ALIGNED."""
        return ca.SX(self._cpin.computeFrameJacobian(self._model, self._data, q, frame_id,
                                                     pin.ReferenceFrame.LOCAL_WORLD_ALIGNED))

    def mass_matrix(self, q: ca.SX) -> ca.SX:
        """M(q); Pinocchio's CRBA fills the upper triangle only, so it is mirrored here."""
        upper = ca.triu(ca.SX(self._cpin.crba(self._model, self._data, q)))
        return upper + ca.triu(upper, False).T

    def nonlinear_effects(self, q: ca.SX, v: ca.SX) -> ca.SX:
        """h(q, v) [N, N·m]."""
        return ca.SX(self._cpin.nonLinearEffects(self._model, self._data, q, v))

    def center_of_mass(self, q: ca.SX) -> ca.SX:
        """Centre of mass [m]."""
        return ca.SX(self._cpin.centerOfMass(self._model, self._data, q, False))


def available_sources() -> tuple[SourceKind, ...]:
    """The sources usable in this environment, preferred first."""
    if _pinocchio_casadi_available():
        return (SourceKind.PINOCCHIO_CASADI, SourceKind.SPATIAL_ALGEBRA)
    return (SourceKind.SPATIAL_ALGEBRA,)


def make_source(model: pin.Model, kind: SourceKind | None = None) -> DynamicsSource:
    """The symbolic dynamics of ``model`` from the requested (or preferred) source.

    Args:
        model: The numeric Pinocchio model.
        kind: Which source; None picks ``pinocchio.casadi`` when importable.

    Raises:
        ModelError: If the requested source is unavailable or the model has an unsupported joint.
    """
    kind = kind or available_sources()[0]
    if kind is SourceKind.PINOCCHIO_CASADI:
        return PinocchioCasadiSource(model)
    return SpatialAlgebraSource(model)
