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

Module cache (``_load``): one Biped per (resolved URDF, source, foot), as :func:`load_biped`
documents; each robot keeps its own built Functions (``Biped.cached``).
"""

from __future__ import annotations

import functools
import importlib.resources
import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin

from phasewalk.exceptions import ModelError
from phasewalk.model.layout import (
    ACTUATED,
    LEG_JOINTS,
    LEG_START,
    BipedFrame,
    Foot,
)
from phasewalk.model import contact, ik, impact, outputs
from phasewalk.model.sources import DynamicsSource, SourceKind, make_source
from phasewalk.problem import Stance

__all__ = ["Biped", "default_urdf", "foot_from_urdf", "load_biped"]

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
    expected = {f"{s.value}_{j}": LEG_START[s] + k
                for s in Stance for k, j in enumerate(LEG_JOINTS)}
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

    def output_map(self, stance: Stance) -> ca.Function:
        """``output_map_<stance>(q, v) -> (r[9], J_r[9×12], jdot_r_v[9])`` of Eq. 20."""
        return self.cached(f"output_map_{stance.value}",
                           functools.partial(outputs.build_output_map, self, stance))

    def guard(self, stance: Stance) -> ca.Function:
        """``guard_<stance>(q, v, terrain_height) -> (height, vertical_velocity)`` of the swing
        ankle (Section 5.1)."""
        return self.cached(f"guard_{stance.value}",
                           functools.partial(outputs.build_guard, self, stance))

    def stance_constraint(self, stance: Stance) -> ca.Function:
        """``stance_constraint_<stance>(q, v) -> (J_p[3×12], jdot_p_v[3], J_omega[3×12])``."""
        return self.cached(f"stance_constraint_{stance.value}",
                           functools.partial(contact.build_stance_constraint, self, stance))

    def stance_dynamics(self, stance: Stance) -> ca.Function:
        """``stance_dynamics_<stance>(q, v, tau[6], tau_ankle[3]) -> (vdot[12], force[3])``."""
        return self.cached(f"stance_dynamics_{stance.value}",
                           functools.partial(contact.build_stance_dynamics, self, stance))

    def decoupling(self, stance: Stance) -> ca.Function:
        """``decoupling_<stance>(q, v) -> (D[9×9], drift[9])``: r̈ = D (τ, τ_ankle) + drift."""
        return self.cached(f"decoupling_{stance.value}",
                           functools.partial(contact.build_decoupling, self, stance))

    def impact_map(self, landing: Stance) -> ca.Function:
        """``impact_map_<landing>(q, v_minus) -> (v_plus[12], impulse[3])`` of Eq. 11."""
        return self.cached(f"impact_map_{landing.value}",
                           functools.partial(impact.build_impact_map, self, landing))

    def leg_inverse_kinematics(self, side: Stance) -> ca.Function:
        """``leg_inverse_kinematics_<side>(hip, trunk_rpy, ankle) -> (angles[3], reach[3])``."""
        return self.cached(f"leg_inverse_kinematics_{side.value}",
                           functools.partial(ik.build_leg_inverse_kinematics, self, side))

    def inverse_kinematics(self, stance: Stance) -> ca.Function:
        """``inverse_kinematics_<stance>(p[9], p_dot[9], stance_ankle[3]) -> (q[12], v[12])``
        (unchecked; :meth:`solve_inverse_kinematics` checks reach and limits)."""
        return self.cached(f"inverse_kinematics_{stance.value}",
                           functools.partial(ik.build_inverse_kinematics, self, stance))

    def solve_inverse_kinematics(self, stance: Stance, p: np.ndarray, p_dot: np.ndarray,
                                 stance_ankle: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Checked r⁻¹: (q, v) from outputs p, ṗ and the stance ankle; see
        :func:`phasewalk.model.ik.solve_inverse_kinematics`."""
        return ik.solve_inverse_kinematics(self, stance, p, p_dot, stance_ankle)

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


def foot_from_urdf(path: Path) -> Foot:
    """The foot the URDF describes in its ``left_ankle`` link.

    The sole is the link's box collision geometry (size x = length, y = width, z = thickness;
    its bottom face must hold the ankle point, i.e. its origin z = thickness / 2) and the
    foot mass the link's inertial mass. A link without a box sole gives the default
    0.2 m × 0.1 m × 0.01 m sole; one without an inertial gives a massless foot.

    Raises:
        ModelError: If the sole box does not sit with its bottom face on the ankle point.
    """
    link = ET.parse(path).getroot().find(f"link[@name='{BipedFrame.LEFT_ANKLE.value}']")
    default = Foot()
    if link is None:
        return default
    mass_el = link.find("inertial/mass")
    mass = float(mass_el.get("value", "0")) if mass_el is not None else 0.0
    box = link.find("collision/geometry/box")
    if box is None:
        return Foot(default.length, default.width, default.friction, default.thickness, mass)
    length, width, thickness = (float(x) for x in box.get("size", "").split())
    origin = link.find("collision/origin")
    xyz = [float(x) for x in origin.get("xyz", "0 0 0").split()] if origin is not None else [0, 0, 0]
    if max(abs(xyz[0]), abs(xyz[1]), abs(xyz[2] - thickness / 2)) > 1e-9:
        raise ModelError(f"{path}: the sole box of {BipedFrame.LEFT_ANKLE.value!r} has origin "
                         f"{xyz}; it must be (0, 0, thickness/2 = {thickness / 2:g}) so that "
                         "its bottom face holds the ankle point")
    return Foot(length, width, default.friction, thickness, mass)


@functools.cache
def _load(path: Path, kind: SourceKind | None, foot: Foot | None) -> Biped:
    if not path.is_file():
        raise ModelError(f"URDF {path} does not exist")
    try:
        model = pin.buildModelFromUrdf(str(path), _floating_base())
    except (RuntimeError, ValueError) as e:
        raise ModelError(f"URDF {path} cannot be parsed: {e}") from None
    _check_layout(model, path)
    dynamics = make_source(model, kind)
    return Biped(model, path, SourceKind(dynamics.name),
                 foot if foot is not None else foot_from_urdf(path), dynamics)


def load_biped(urdf: Path | None = None, source: SourceKind | None = None,
               foot: Foot | None = None) -> Biped:
    """Load the biped and add its composite floating base.

    Args:
        urdf: The URDF; None for the bundled ``models/biped.urdf``.
        source: Symbolic-dynamics source; None prefers ``pinocchio.casadi`` when importable.
        foot: Foot support polygon and friction; None for the URDF's (:func:`foot_from_urdf`).
            Its mass is the URDF's either way (the foot link's inertia is in the model).

    Raises:
        ModelError: If the file is missing or unparsable, lacks a needed joint or frame, or
            has a joint type the source does not support.

    Loading the same file with the same options again returns the same (cached) object.
    """
    return _load(Path(urdf).resolve() if urdf is not None else default_urdf(), source, foot)
