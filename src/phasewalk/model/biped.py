"""The 9-DoF biped: loading, index layout, limits, foot data and cached symbolic Functions.

:func:`load_biped` reads ``models/biped.urdf`` (or any URDF with the same joint and frame
names) and adds the 6-DoF floating base as a composite root joint of PX, PY, PZ, RZ, RY, RX,
so q, v ∈ R¹² with q̇ = v:

====  ===========================================  =============================
q     coordinate                                   constant
====  ===========================================  =============================
0:3   hip-midpoint (trunk origin) x, y, z [m]      ``BASE_POSITION``
3     trunk yaw [rad]                              ``YAW``
4     trunk pitch [rad]                            ``PITCH``
5     trunk roll [rad]                             ``ROLL``
6:9   left hip roll, hip pitch, knee [rad]         ``leg_slice(Stance.LEFT)``
9:12  right hip roll, hip pitch, knee [rad]        ``leg_slice(Stance.RIGHT)``
====  ===========================================  =============================

The trunk rotation is R = R_z(yaw) R_y(pitch) R_x(roll). Signs: hip roll about +x (positive
moves the foot to +y), hip pitch and knee about +y (negative hip pitch swings the leg forward;
the knee bends only positively, the foot moving backward).
"""

from __future__ import annotations

import enum
import functools
import importlib.resources
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin

from phasewalk.exceptions import ModelError
from phasewalk.model.sources import DynamicsSource, SourceKind, make_source
from phasewalk.problem import Stance

__all__ = [
    "ACTUATED",
    "BASE_POSITION",
    "BIPED_FOOT",
    "HIP_PITCH",
    "HIP_ROLL",
    "KNEE",
    "PITCH",
    "ROLL",
    "YAW",
    "Biped",
    "BipedFrame",
    "Foot",
    "default_urdf",
    "leg_slice",
    "load_biped",
]

BASE_POSITION = slice(0, 3)
YAW, PITCH, ROLL = 3, 4, 5
HIP_ROLL, HIP_PITCH, KNEE = 0, 1, 2
ACTUATED = slice(6, 12)
_LEG_START = {Stance.LEFT: 6, Stance.RIGHT: 9}
_JOINTS = ("hip_roll", "hip_pitch", "knee")


def leg_slice(side: Stance) -> slice:
    """Indices in q and v of one leg's hip roll, hip pitch and knee."""
    return slice(_LEG_START[side], _LEG_START[side] + 3)


class BipedFrame(enum.Enum):
    """Points of interest; values are the Pinocchio frame names."""

    HIP = "trunk"
    """Trunk origin = hip midpoint (the paper's CoM approximation); its rotation is the trunk's."""
    LEFT_ANKLE = "left_ankle"
    """Left shank end (its rotation and angular velocity are the left shank's)."""
    RIGHT_ANKLE = "right_ankle"
    """Right shank end."""

    @classmethod
    def ankle(cls, side: Stance) -> BipedFrame:
        """The ankle frame of one leg."""
        return cls.LEFT_ANKLE if side is Stance.LEFT else cls.RIGHT_ANKLE


@dataclass(frozen=True, slots=True)
class Foot:
    """The light flat foot under each ankle (not a link: Assumption 2 keeps it flat and static).

    Attributes:
        length: Sagittal size of the support polygon, centred under the ankle [m].
        width: Lateral size of the support polygon, centred under the ankle [m].
        friction: Coulomb friction coefficient μ between foot and ground [-].
    """

    length: float = 0.2
    width: float = 0.1
    friction: float = 0.8


BIPED_FOOT = Foot()
"""The foot of ``models/biped.urdf`` (see ``models/README.md``)."""


def default_urdf() -> Path:
    """Path of the bundled ``biped.urdf`` (wheel: ``phasewalk/models``; checkout: ``models/``)."""
    bundled = importlib.resources.files("phasewalk").joinpath("models", "biped.urdf")
    if bundled.is_file():
        return Path(str(bundled))
    return Path(__file__).resolve().parents[3] / "models" / "biped.urdf"


def _floating_base() -> pin.JointModelComposite:
    base = pin.JointModelComposite()
    for joint in (pin.JointModelPX(), pin.JointModelPY(), pin.JointModelPZ(),
                  pin.JointModelRZ(), pin.JointModelRY(), pin.JointModelRX()):
        base.addJoint(joint)
    return base


def _check_layout(model: pin.Model, path: Path) -> None:
    expected = {f"{s.value}_{j}": _LEG_START[s] + k for s in Stance for k, j in enumerate(_JOINTS)}
    for name, idx in expected.items():
        if not model.existJointName(name):
            raise ModelError(f"{path}: joint {name!r} is missing (the biped needs "
                             f"{', '.join(expected)})")
        got = model.joints[model.getJointId(name)].idx_v
        if got != idx:
            raise ModelError(f"{path}: joint {name!r} sits at v[{got}], expected v[{idx}]")
    for frame in BipedFrame:
        if not model.existFrame(frame.value):
            raise ModelError(f"{path}: frame {frame.value!r} is missing")
    if model.nq != 12 or model.nv != 12:
        raise ModelError(f"{path}: nq = {model.nq}, nv = {model.nv}; expected 12 and 12")


@dataclass(frozen=True, slots=True, eq=False)
class Biped:
    """The loaded biped; Functions are built on first use and cached.

    Attributes:
        model: Numeric Pinocchio model (floating base included).
        urdf: The URDF it was read from.
        source: Where the symbolic dynamics come from.
        foot: Foot support polygon and friction.
    """

    model: pin.Model = field(repr=False)
    urdf: Path
    source: SourceKind
    foot: Foot
    _dynamics: DynamicsSource = field(repr=False)
    _cache: dict[str, ca.Function] = field(default_factory=dict, repr=False)

    @property
    def nv(self) -> int:
        """Tangent dimension (= nq = 12)."""
        return int(self.model.nv)

    @property
    def mass(self) -> float:
        """Total mass [kg]."""
        return float(sum(i.mass for i in self.model.inertias))

    @property
    def gravity(self) -> np.ndarray:
        """Gravity acceleration in the world frame [m/s²]."""
        return np.array(self.model.gravity.linear)

    @property
    def joint_lower(self) -> np.ndarray:
        """Lower limits of the six leg joints, q[6:12] [rad]."""
        return np.array(self.model.lowerPositionLimit[ACTUATED])

    @property
    def joint_upper(self) -> np.ndarray:
        """Upper limits of the six leg joints, q[6:12] [rad]."""
        return np.array(self.model.upperPositionLimit[ACTUATED])

    @property
    def torque_limit(self) -> np.ndarray:
        """Symmetric torque bounds of the six leg joints [N·m]."""
        return np.array(self.model.effortLimit[ACTUATED])

    def frame_id(self, frame: BipedFrame) -> int:
        """Pinocchio frame id of a point of interest."""
        return int(self.model.getFrameId(frame.value))

    def cached(self, key: str, build: Callable[[], ca.Function]) -> ca.Function:
        """The Function stored under ``key``, built by ``build()`` on first request."""
        if key not in self._cache:
            self._cache[key] = build()
        return self._cache[key]

    @staticmethod
    def symbols() -> tuple[ca.SX, ca.SX]:
        """Fresh SX symbols q and v (12 each)."""
        return ca.SX.sym("q", 12), ca.SX.sym("v", 12)

    def mass_matrix(self) -> ca.Function:
        """``mass_matrix(q[12]) -> M[12×12]``: joint-space inertia M(q)."""
        return self.cached("mass_matrix", functools.partial(self._build_basic, "mass_matrix"))

    def nonlinear_effects(self) -> ca.Function:
        """``nonlinear_effects(q[12], v[12]) -> h[12]``: h(q, v) = C(q, v) v + g(q) [N, N·m]."""
        return self.cached("nonlinear_effects",
                           functools.partial(self._build_basic, "nonlinear_effects"))

    def center_of_mass(self) -> ca.Function:
        """``center_of_mass(q[12]) -> com[3]``: whole-body CoM [m]."""
        return self.cached("center_of_mass", functools.partial(self._build_basic, "center_of_mass"))

    def frame_kinematics(self, frame: BipedFrame) -> ca.Function:
        """``<frame>_kinematics(q, v) -> (position[3], rotation[3×3], jacobian[6×12], jdot_v[6])``.

        The Jacobian is LOCAL_WORLD_ALIGNED (rows ṗ then ω, world axes); ``jdot_v`` = J̇(q, v) v,
        the point's classical acceleration at v̇ = 0 [m/s², rad/s²].
        """
        name = "hip" if frame is BipedFrame.HIP else frame.value
        return self.cached(f"{name}_kinematics",
                           functools.partial(self._build_frame, frame, f"{name}_kinematics"))

    def _build_basic(self, what: str) -> ca.Function:
        q, v = self.symbols()
        if what == "mass_matrix":
            return ca.Function(what, [q], [self._dynamics.mass_matrix(q)], ["q"], ["M"],
                               {"cse": True})
        if what == "center_of_mass":
            return ca.Function(what, [q], [self._dynamics.center_of_mass(q)], ["q"], ["com"],
                               {"cse": True})
        return ca.Function(what, [q, v], [self._dynamics.nonlinear_effects(q, v)], ["q", "v"],
                           ["h"], {"cse": True})

    def _build_frame(self, frame: BipedFrame, name: str) -> ca.Function:
        q, v = self.symbols()
        rotation, position = self._dynamics.frame_pose(q, self.frame_id(frame))
        jac = self._dynamics.frame_jacobian(q, self.frame_id(frame))
        jdot_v = ca.jtimes(jac @ v, q, v)
        return ca.Function(name, [q, v], [position, rotation, jac, jdot_v], ["q", "v"],
                           ["position", "rotation", "jacobian", "jdot_v"], {"cse": True})


@functools.cache
def _load(path: Path, kind: SourceKind | None, foot: Foot) -> Biped:
    if not path.is_file():
        raise ModelError(f"URDF {path} does not exist")
    try:
        model = pin.buildModelFromUrdf(str(path), _floating_base())
    except (RuntimeError, ValueError) as e:
        raise ModelError(f"URDF {path} cannot be parsed: {e}") from None
    _check_layout(model, path)
    dynamics = make_source(model, kind)
    return Biped(model, path, SourceKind(dynamics.name), foot, dynamics)


def load_biped(urdf: Path | None = None, source: SourceKind | None = None,
               foot: Foot = BIPED_FOOT) -> Biped:
    """Load the biped and add its composite floating base.

    Args:
        urdf: The URDF; None for the bundled ``models/biped.urdf``.
        source: Symbolic-dynamics source; None prefers ``pinocchio.casadi`` when importable.
        foot: Foot support polygon and friction.

    Raises:
        ModelError: If the file is missing or unparsable, lacks a needed joint or frame, or
            has a joint type the source does not support.

    Loading the same file with the same options again returns the same (cached) object.
    """
    return _load(Path(urdf).resolve() if urdf is not None else default_urdf(), source, foot)
