r"""The robot drawn from its URDF: link shapes posed every tick, level soles, CoP and contact force.

Each link with a ``<visual>`` becomes one entity ``world/robot/<link>`` whose shapes (boxes,
cylinders, spheres, meshes, at their URDF origins) are logged once, statically, and whose pose
— the link's frame from Pinocchio's forward kinematics — is a ``Transform3D`` per tick. A
sphere marks the joint at the origin of every link below the trunk (hips, knees). The legs
take the colour of their side (names starting ``left``/``right``).

The feet are special. The foot (``Foot``) is a box sole whose bottom face holds the ankle
point; the Pinocchio model makes it rigid with the shank, the MuJoCo engine gives it ankle
hinges, and q holds no foot orientation either way. The sole is flat on the ground in stance
(Assumption 2), so the soles are drawn level at each ankle point, turned only by the shank's
yaw, with the foot's length, width and thickness, instead of the ankle link's URDF box turned
with the shank.

The stance sole's centre of pressure follows from the ankle torques (``contact_limits``):
CoP = a + (−τ_y / f_z, τ_x / f_z, 0) for the ankle a; it is drawn on the sole's top face, and
the ground reaction force f as an arrow from there, 1 mm per newton.

Everything that changes per tick is a transform of static geometry, so the 3D view can show
the history of the trails (a visible time range from −∞ to the cursor) while the robot, the
CoP and the force arrow show only their pose at the cursor.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
import rerun as rr

from phasewalk.exceptions import ModelError
from phasewalk.model.layout import BipedFrame, Foot
from phasewalk.problem import Stance
from phasewalk.recording import style

__all__ = ["FORCE_SCALE", "RobotPoses", "sole_thickness", "Visual", "link_side", "robot_poses", "urdf_visuals"]

FORCE_SCALE = 1e-3
"""Length of the ground-reaction-force arrow per newton [m/N]."""

SOLE_THICKNESS = 0.01
"""Drawn thickness of a sole whose ``Foot`` gives none [m]."""


@dataclass(frozen=True, slots=True)
class Visual:
    """One ``<visual>`` of a URDF link.

    Attributes:
        link: The link's name.
        shape: ``"box"``, ``"cylinder"``, ``"sphere"`` or ``"mesh"``.
        size: Box sizes (3), cylinder (radius, length), sphere (radius,) or mesh scale (3) [m].
        translation: Origin of the shape in the link frame [m] (3).
        rotation: Its rotation in the link frame (3×3).
        mesh: Mesh file for ``"mesh"``, else None.
    """

    link: str
    shape: str
    size: tuple[float, ...]
    translation: np.ndarray
    rotation: np.ndarray
    mesh: Path | None = None


def _floats(text: str | None, n: int, default: float, where: str) -> tuple[float, ...]:
    if text is None:
        return (default,) * n
    try:
        values = tuple(float(v) for v in text.split())
    except ValueError as e:
        raise ModelError(f"{where}: {text!r} is not {n} numbers") from e
    if len(values) != n:
        raise ModelError(f"{where}: {text!r} has {len(values)} numbers, expected {n}")
    return values


def urdf_visuals(path: str | Path) -> tuple[Visual, ...]:
    """The visual shapes of every link of a URDF, in file order.

    Raises:
        ModelError: If the file cannot be read or a shape is malformed.
    """
    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as e:
        raise ModelError(f"URDF {str(path)!r} cannot be read: {e}") from e
    out = []
    for link in root.iter("link"):
        name = link.get("name", "")
        for i, vis in enumerate(link.findall("visual")):
            where = f"{path.name}: link {name!r} visual {i}"
            origin = vis.find("origin")
            xyz = _floats(origin.get("xyz") if origin is not None else None, 3, 0.0, where)
            rpy = _floats(origin.get("rpy") if origin is not None else None, 3, 0.0, where)
            rotation = pin.rpy.rpyToMatrix(*rpy)
            geometry = vis.find("geometry")
            shape = next(iter(geometry), None) if geometry is not None else None
            if shape is None:
                raise ModelError(f"{where}: no geometry")
            if shape.tag == "box":
                size = _floats(shape.get("size"), 3, 0.0, where)
            elif shape.tag == "cylinder":
                size = (float(shape.get("radius", 0)), float(shape.get("length", 0)))
            elif shape.tag == "sphere":
                size = (float(shape.get("radius", 0)),)
            elif shape.tag == "mesh":
                size = _floats(shape.get("scale"), 3, 1.0, where)
            else:
                raise ModelError(f"{where}: geometry {shape.tag!r} is not box, cylinder, sphere "
                                 f"or mesh")
            mesh = (path.parent / shape.get("filename", "").removeprefix("file://")
                    if shape.tag == "mesh" else None)
            out.append(Visual(name, shape.tag, size, np.array(xyz), rotation, mesh))
    return tuple(out)


def link_side(name: str) -> Stance | None:
    """The leg a link belongs to, from its name (None for the trunk and anything else)."""
    for side in Stance:
        if name.startswith(side.value):
            return side
    return None


def _quat(rotation: np.ndarray) -> list[float]:
    """(x, y, z, w) of a rotation matrix."""
    return list(pin.Quaternion(np.asarray(rotation)).coeffs())


def _log_shape(rec: rr.RecordingStream, entity: str, v: Visual, colour: style.Rgb) -> None:
    quat = [_quat(v.rotation)]
    center = [v.translation]
    if v.shape == "box":
        rec.log(entity, rr.Boxes3D(half_sizes=[np.array(v.size) / 2], centers=center,
                                   quaternions=quat, colors=[colour], fill_mode="solid"),
                static=True)
    elif v.shape == "cylinder":
        rec.log(entity, rr.Cylinders3D(radii=[v.size[0]], lengths=[v.size[1]], centers=center,
                                       quaternions=quat, colors=[colour], fill_mode="solid"),
                static=True)
    elif v.shape == "sphere":
        rec.log(entity, rr.Ellipsoids3D(half_sizes=[[v.size[0]] * 3], centers=center,
                                        colors=[colour], fill_mode="solid"), static=True)
    elif v.mesh is not None and v.mesh.is_file():
        rec.log(entity, rr.Asset3D(path=v.mesh), static=True)
        rec.log(entity, rr.Transform3D(translation=v.translation, mat3x3=v.rotation
                                       @ np.diag(v.size)), static=True)


@dataclass(frozen=True, slots=True)
class RobotPoses:
    """The robot's drawable state per logged tick.

    Attributes:
        links: World pose of each drawn link frame: name → (translations (n, 3) [m],
            quaternions (n, 4) as x, y, z, w).
        ankles: Ankle point of each side, (n, 3) [m].
        yaw: Shank yaw of each side, (n,) [rad].
    """

    links: dict[str, tuple[np.ndarray, np.ndarray]]
    ankles: dict[Stance, np.ndarray]
    yaw: dict[Stance, np.ndarray]


def robot_poses(model: pin.Model, q: np.ndarray, links: list[str]) -> RobotPoses:
    """Forward kinematics of every configuration in ``q`` (n, nq) for the named link frames."""
    data = model.createData()
    ids = {name: model.getFrameId(name) for name in links}
    ankle_ids = {s: model.getFrameId(BipedFrame.ankle(s).value) for s in Stance}
    n = len(q)
    trans = {name: np.zeros((n, 3)) for name in links}
    quats = {name: np.zeros((n, 4)) for name in links}
    ankles = {s: np.zeros((n, 3)) for s in Stance}
    yaw = {s: np.zeros(n) for s in Stance}
    for i in range(n):
        pin.framesForwardKinematics(model, data, q[i])
        for name, fid in ids.items():
            pose = data.oMf[fid]
            trans[name][i] = pose.translation
            quats[name][i] = _quat(pose.rotation)
        for s, fid in ankle_ids.items():
            pose = data.oMf[fid]
            ankles[s][i] = pose.translation
            yaw[s][i] = math.atan2(pose.rotation[1, 0], pose.rotation[0, 0])
    return RobotPoses({k: (trans[k], quats[k]) for k in links}, ankles, yaw)


def log_robot(rec: rr.RecordingStream, model: pin.Model, urdf: Path, foot: Foot,
              t: np.ndarray, q: np.ndarray, every: int = 1) -> RobotPoses:
    """Log the posed robot (module docstring); returns the poses at every tick.

    Args:
        rec: The recording.
        model: The robot's Pinocchio model.
        urdf: Its URDF (for the shapes).
        foot: The sole's size.
        t: Tick times [s] (T,).
        q: Configurations (T, nq).
        every: Pose the robot every this many ticks.
    """
    rows = np.arange(0, len(t), max(1, every))
    times = rr.TimeColumn("sim_time", duration=np.asarray(t)[rows])
    soles = {BipedFrame.ankle(s).value for s in Stance}
    visuals = [v for v in urdf_visuals(urdf) if v.link not in soles and model.existFrame(v.link)]
    links = list(dict.fromkeys(v.link for v in visuals))
    joint_links = [name for name in links
                   if model.frames[model.getFrameId(name)].parentJoint > 1]
    poses = robot_poses(model, q, list(dict.fromkeys(links + joint_links)))
    for k, v in enumerate(visuals):
        side = link_side(v.link)
        colour = style.TRUNK if side is None else style.side_colour(side)
        _log_shape(rec, f"world/robot/{v.link}/shape_{k}", v, colour)
    for name in joint_links:
        side = link_side(name)
        colour = style.TRUNK if side is None else style.side_colour(side, 0.6)
        radius = max((v.size[0] for v in visuals if v.link == name and v.shape == "cylinder"),
                     default=0.04) * 1.15
        rec.log(f"world/robot/{name}/joint", rr.Ellipsoids3D(
            half_sizes=[[radius] * 3], colors=[colour], fill_mode="solid"), static=True)
    for name, (trans, quat) in poses.links.items():
        rr.send_columns(f"world/robot/{name}", indexes=[times], columns=rr.Transform3D.columns(
            translation=trans[rows], quaternion=quat[rows]), recording=rec)
    thick = sole_thickness(foot)
    for side in Stance:
        entity = f"world/robot/{side.value}_sole"
        rec.log(entity, rr.Boxes3D(
            half_sizes=[[foot.length / 2, foot.width / 2, thick / 2]],
            centers=[[0.0, 0.0, thick / 2]], colors=[style.side_colour(side, 0.75)],
            fill_mode="solid"), static=True)
        half = poses.yaw[side][rows] / 2
        quat = np.column_stack([np.zeros_like(half), np.zeros_like(half), np.sin(half),
                                np.cos(half)])
        rr.send_columns(entity, indexes=[times], columns=rr.Transform3D.columns(
            translation=poses.ankles[side][rows], quaternion=quat), recording=rec)
    return poses


def sole_thickness(foot: Foot) -> float:
    """The foot's sole thickness [m] (``SOLE_THICKNESS`` if it gives none)."""
    return float(getattr(foot, "thickness", 0.0) or SOLE_THICKNESS)


def centre_of_pressure(ankle: np.ndarray, tau_ankle: np.ndarray, force: np.ndarray
                       ) -> np.ndarray:
    """CoP per tick [m] (n, 3) under the stance ankle (module docstring); the ankle if f_z ≤ 0."""
    fz = force[:, 2]
    ok = fz > 1e-9
    safe = np.where(ok, fz, 1.0)
    d = np.column_stack([np.where(ok, -tau_ankle[:, 1] / safe, 0.0),
                         np.where(ok, tau_ankle[:, 0] / safe, 0.0), np.zeros(len(fz))])
    return ankle + d


def log_contact(rec: rr.RecordingStream, times: rr.TimeColumn, cop: np.ndarray,
                force: np.ndarray, thickness: float = SOLE_THICKNESS) -> None:
    """The CoP as a point on the stance sole (of ``thickness`` [m]) and the contact force as
    an arrow from it."""
    top = cop + np.array([0.0, 0.0, thickness + 0.002])
    rec.log("world/contact/cop", rr.Points3D([[0.0, 0.0, 0.0]], radii=[0.012],
                                             colors=[style.COP], labels=["CoP"]), static=True)
    rr.send_columns("world/contact/cop", indexes=[times],
                    columns=rr.Transform3D.columns(translation=top), recording=rec)
    rec.log("world/contact/force", rr.Arrows3D(vectors=[[0.0, 0.0, 1.0]], radii=[-3.0],
                                               colors=[style.FORCE]), static=True)
    rr.send_columns("world/contact/force", indexes=[times], columns=rr.Transform3D.columns(
        translation=top, mat3x3=[_arrow_frame(f * FORCE_SCALE) for f in force]), recording=rec)


def _arrow_frame(vector: np.ndarray) -> np.ndarray:
    """A matrix mapping e_z to ``vector`` and e_x, e_y to unit vectors normal to it."""
    n = float(np.linalg.norm(vector))
    if n < 1e-9:
        return np.diag([1.0, 1.0, 1e-9])
    z = vector / n
    helper = np.array([0.0, 1.0, 0.0]) if abs(z[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), vector])
