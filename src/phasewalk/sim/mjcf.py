r"""The MuJoCo model of the biped, built from its URDF, its foot and the problem's terrain.

The MJCF is generated, not hand-written, so it cannot drift from the URDF that the controller's
Pinocchio model reads:

- the trunk gets the floating base as three slide joints (x, y, z) then three hinges (z, y, x),
  so R = R_z R_y R_x and MuJoCo's qpos / qvel of those six joints equal phasewalk's q[0:6] /
  v[0:6] one to one (``models/README.md``);
- every URDF link with an inertial becomes a body with the same mass, CoM and inertia; every
  revolute joint a hinge with the same axis, origin and range; a massless link between two
  joints (the hip roll link) folds into its child body, which then carries both hinges in order
  (MuJoCo composes a body's joints parent-first, as the URDF chain does);
- the ankle links become the feet: bodies at the shank ends with three ankle hinges (z, y, x,
  through the ankle point) and a box sole of the foot's size whose bottom face holds the ankle
  point (:class:`~phasewalk.model.layout.Foot`); their mass and inertia are the URDF's;
- the terrain is one static box per foothold, its top at the foothold's height (see
  :func:`terrain_boxes`);
- only soles and terrain collide (soles with terrain, not with each other); contacts have the
  problem's friction μ, an elliptic friction cone and ``solref = (time constant, 1)``.

With the ankle angles at 0 the feet are rigid with the shanks as in the Pinocchio model, so
the kinematics, M and h of the 12 phasewalk coordinates agree to rounding
(``tests/test_mujoco_engine.py``).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from phasewalk.exceptions import ModelError
from phasewalk.model.layout import BipedFrame, Foot

__all__ = ["ANKLE_AXES", "BASE_JOINTS", "MjcfOptions", "build_mjcf", "terrain_boxes"]

BASE_JOINTS = ("base_x", "base_y", "base_z", "base_yaw", "base_pitch", "base_roll")
"""Names of the floating base's joints, in q order."""
ANKLE_AXES = ("z", "y", "x")
"""Axes of each foot's three ankle hinges, parent first (R_ankle = R_z R_y R_x)."""
_AXIS = {"x": "1 0 0", "y": "0 1 0", "z": "0 0 1"}
TERRAIN_EXTENT = 5.0
"""How far the first and last terrain boxes reach beyond their footholds (x) and the terrain
reaches to each side (y) [m]."""
TERRAIN_DEPTH = 1.0
"""Depth of the terrain boxes below the lowest foothold [m]."""


@dataclass(frozen=True, slots=True)
class MjcfOptions:
    """Numbers of the MuJoCo model that the URDF does not hold.

    Attributes:
        timestep: Integration step [s].
        friction: Sole-ground friction coefficient μ [-].
        contact_time_constant: Time constant of the soft contact (``solref[0]``) [s].
        elliptic: Elliptic friction cone (else pyramidal).
    """

    timestep: float = 5e-4
    friction: float = 0.8
    contact_time_constant: float = 5e-3
    elliptic: bool = True


def terrain_boxes(footholds: np.ndarray) -> list[tuple[float, float, float]]:
    """The ground as flat patches: one per foothold, (x_start, x_end, height) [m].

    The ground between footholds is a step: patch k is level at z_foot,k from the midpoint
    between foothold k − 1 and k to the midpoint between k and k + 1, so each height change is
    a vertical riser halfway between two consecutive footholds. The first patch reaches
    ``TERRAIN_EXTENT`` behind the first foothold, the last as far beyond the last.

    Args:
        footholds: Foothold positions (x, y, z) in walking order [m] (N×3).
    """
    f = np.asarray(footholds, dtype=float)
    order = np.argsort(f[:, 0], kind="stable")
    f = f[order]
    mids = 0.5 * (f[1:, 0] + f[:-1, 0])
    starts = np.r_[f[0, 0] - TERRAIN_EXTENT, mids]
    ends = np.r_[mids, f[-1, 0] + TERRAIN_EXTENT]
    return [(float(a), float(b), float(z)) for a, b, z in zip(starts, ends, f[:, 2], strict=True)]


def _vec(text: str | None, default: str = "0 0 0") -> np.ndarray:
    return np.array([float(x) for x in (text or default).split()])


def _fmt(v: np.ndarray | list[float] | tuple[float, ...]) -> str:
    return " ".join(f"{float(x):.17g}" for x in v)


def _check_rpy(elem: ET.Element | None, where: str) -> None:
    if elem is not None and np.abs(_vec(elem.get("rpy"))).max() > 0.0:
        raise ModelError(f"{where}: the MuJoCo builder supports origins without rotation only "
                         f"(rpy = {elem.get('rpy')})")


def _inertial_xml(link: ET.Element, where: str) -> str:
    inertial = link.find("inertial")
    if inertial is None:
        return ""
    origin = inertial.find("origin")
    _check_rpy(origin, where)
    mass = float(inertial.find("mass").get("value"))  # type: ignore[union-attr]
    i = inertial.find("inertia")
    assert i is not None
    full = [float(i.get(k, "0")) for k in ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")]
    pos = _vec(origin.get("xyz") if origin is not None else None)
    return f'<inertial pos="{_fmt(pos)}" mass="{mass:.17g}" fullinertia="{_fmt(full)}"/>'


class _Urdf:
    def __init__(self, path: Path) -> None:
        root = ET.parse(path).getroot()
        self.path = path
        self.links = {lk.get("name"): lk for lk in root.findall("link")}
        self.children: dict[str, list[ET.Element]] = {}
        for j in root.findall("joint"):
            self.children.setdefault(j.find("parent").get("link"), []).append(j)  # type: ignore[union-attr]

    def has_mass(self, name: str) -> bool:
        m = self.links[name].find("inertial/mass")
        return m is not None and float(m.get("value", "0")) > 0.0


def build_mjcf(urdf: Path, foot: Foot, footholds: np.ndarray, options: MjcfOptions) -> str:
    """The MJCF text of the biped on the terrain of ``footholds``.

    Args:
        urdf: The robot's URDF (phasewalk's joint and frame names).
        foot: The sole (length, width, thickness).
        footholds: Foothold positions (x, y, z) [m] (N×3), for :func:`terrain_boxes`.
        options: Step, friction, contact time constant, friction cone.

    Raises:
        ModelError: If the URDF has a rotated origin or a joint type other than revolute and
            fixed.
    """
    u = _Urdf(Path(urdf))
    feet = {BipedFrame.LEFT_ANKLE.value, BipedFrame.RIGHT_ANKLE.value}
    body_lines: list[str] = []

    def emit_link(name: str, pos: np.ndarray, joints: list[str], depth: int) -> None:
        pad = "  " * depth
        link = u.links[name]
        body_lines.append(f'{pad}<body name="{name}" pos="{_fmt(pos)}">')
        body_lines.extend(pad + "  " + j for j in joints)
        inertial = _inertial_xml(link, f"{u.path}: link {name}")
        if inertial:
            body_lines.append(pad + "  " + inertial)
        if name in feet:
            for ax in ANKLE_AXES:
                body_lines.append(f'{pad}  <joint name="{name}_{ax}" type="hinge" '
                                  f'axis="{_AXIS[ax]}" pos="0 0 0" limited="false"/>')
            half = (foot.length / 2, foot.width / 2, foot.thickness / 2)
            body_lines.append(f'{pad}  <geom name="{name}_sole" type="box" size="{_fmt(half)}" '
                              f'pos="0 0 {foot.thickness / 2:.17g}" contype="1" conaffinity="0" '
                              f'rgba="0.3 0.3 0.3 1"/>')
            body_lines.append(f'{pad}  <site name="{name}" pos="0 0 0" size="0.005"/>')
        for joint in u.children.get(name, []):
            emit_joint(joint, depth + 1, [], np.zeros(3))
        body_lines.append(f"{pad}</body>")

    def emit_joint(joint: ET.Element, depth: int, pending: list[str], offset: np.ndarray
                   ) -> None:
        jname, jtype = joint.get("name"), joint.get("type")
        child = joint.find("child").get("link")  # type: ignore[union-attr]
        origin = joint.find("origin")
        _check_rpy(origin, f"{u.path}: joint {jname}")
        pos = offset + _vec(origin.get("xyz") if origin is not None else None)
        if jtype in ("revolute", "continuous"):
            axis = _vec(joint.find("axis").get("xyz") if joint.find("axis") is not None
                        else None, "1 0 0")
            lim = joint.find("limit")
            rng = ""
            if jtype == "revolute" and lim is not None:
                rng = f' limited="true" range="{lim.get("lower")} {lim.get("upper")}"'
            # A joint folded into a child further down sits at that child's origin minus
            # the folded offset; no joint here has one (massless links have no offset in
            # phasewalk's URDF) and others are rejected below.
            pending = [*pending, f'<joint name="{jname}" type="hinge" axis="{_fmt(axis)}" '
                                 f'pos="0 0 0"{rng}/>']
        elif jtype != "fixed":
            raise ModelError(f"{u.path}: joint {jname} has type {jtype!r}; the MuJoCo builder "
                             "supports revolute and fixed joints")
        grandchildren = u.children.get(child, [])
        if not u.has_mass(child) and child not in feet and len(grandchildren) == 1 and pending:
            g_origin = grandchildren[0].find("origin")
            if g_origin is not None and np.abs(_vec(g_origin.get("xyz"))).max() > 0.0:
                raise ModelError(f"{u.path}: massless link {child} has an offset to its child; "
                                 "the MuJoCo builder folds massless links only at one point")
            emit_joint(grandchildren[0], depth, pending, pos)
            return
        emit_link(child, pos, pending, depth)

    base = [f'<joint name="{n}" type="{"slide" if k < 3 else "hinge"}" '
            f'axis="{_AXIS["xyzzyx"[k]]}" pos="0 0 0" limited="false"/>'
            for k, n in enumerate(BASE_JOINTS)]
    emit_link(BipedFrame.HIP.value, np.zeros(3), base, 2)

    ground = []
    boxes = terrain_boxes(footholds)
    bottom = min(z for _, _, z in boxes) - TERRAIN_DEPTH
    for k, (x0, x1, z) in enumerate(boxes):
        half = (0.5 * (x1 - x0), TERRAIN_EXTENT, 0.5 * (z - bottom))
        centre = (0.5 * (x0 + x1), 0.0, 0.5 * (z + bottom))
        ground.append(f'    <geom name="terrain_{k}" type="box" size="{_fmt(half)}" '
                      f'pos="{_fmt(centre)}" contype="0" conaffinity="1" '
                      f'rgba="0.6 0.6 0.55 1"/>')
    cone = "elliptic" if options.elliptic else "pyramidal"
    mu = options.friction
    return "\n".join([
        '<mujoco model="phasewalk_biped">',
        '  <compiler angle="radian" autolimits="false" boundmass="0" boundinertia="0"/>',
        f'  <option timestep="{options.timestep:.17g}" gravity="0 0 -9.81" cone="{cone}" '
        'integrator="Euler"/>',
        f'  <default><geom friction="{mu:.17g} 0.005 0.0001" condim="3" '
        f'solref="{options.contact_time_constant:.17g} 1" contype="0" conaffinity="0"/>'
        '<joint damping="0" armature="0" frictionloss="0"/></default>',
        "  <worldbody>",
        *ground,
        *body_lines,
        "  </worldbody>",
        "</mujoco>",
    ])
