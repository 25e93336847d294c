"""The numeric Pinocchio model flattened into a chain of one-degree-of-freedom joints.

The spatial-algebra source (:mod:`phasewalk.model.spatial`) needs only what every supported
joint shares: a fixed placement in its parent body, a motion axis and whether it rotates or
slides. Composite joints (the floating base) are unrolled into their sub-joints, each a massless
body except the last, which carries the Pinocchio body's inertia. Fixed URDF joints were already
merged by Pinocchio's parser, so the ankle points are frames on the shank bodies.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from phasewalk.exceptions import ModelError

__all__ = ["ElementaryJoint", "KinematicTree", "flatten"]

_AXES = {"X": (1.0, 0.0, 0.0), "Y": (0.0, 1.0, 0.0), "Z": (0.0, 0.0, 1.0)}


@dataclass(frozen=True, slots=True)
class ElementaryJoint:
    """A 1-DoF joint of the flattened chain.

    Attributes:
        name: Pinocchio joint name, with ``[k]`` appended for sub-joint k of a composite.
        parent: Index of the parent elementary joint's body, or -1 for the world.
        rotation: Rotation of the joint frame in the parent body frame (3×3) [-].
        translation: Position of the joint frame in the parent body frame [m].
        axis: Motion axis in the joint frame (unit for revolute joints) [-].
        revolute: True for a revolute joint, False for a prismatic one.
        index: Index in q and v.
        mass: Body mass [kg] (0 for inner sub-bodies of a composite).
        lever: Body centre of mass in the joint frame [m].
        inertia: Rotational inertia about the centre of mass, joint frame (3×3) [kg·m²].
        pin_joint: The Pinocchio joint id whose body this is, or -1 for an inner sub-body.
    """

    name: str
    parent: int
    rotation: np.ndarray
    translation: np.ndarray
    axis: np.ndarray
    revolute: bool
    index: int
    mass: float
    lever: np.ndarray
    inertia: np.ndarray
    pin_joint: int


@dataclass(frozen=True, slots=True)
class KinematicTree:
    """The flattened chain, in topological order.

    Attributes:
        joints: The elementary joints; a parent always precedes its children.
        body_of_pin_joint: For each Pinocchio joint id ≥ 1, the elementary joint carrying its body.
        gravity: Gravity's linear acceleration in the world frame [m/s²].
    """

    joints: tuple[ElementaryJoint, ...]
    body_of_pin_joint: dict[int, int]
    gravity: np.ndarray

    def support(self, e: int) -> list[int]:
        """Elementary joints from the root down to ``e`` (inclusive)."""
        chain = []
        while e >= 0:
            chain.append(e)
            e = self.joints[e].parent
        return chain[::-1]


def _axis_of(jmodel: object, name: str) -> tuple[bool, np.ndarray]:
    """Kind (revolute?) and axis of a 1-DoF Pinocchio joint model, or ModelError."""
    short = jmodel.shortname()  # type: ignore[attr-defined]
    for prefix, revolute in (("JointModelR", True), ("JointModelP", False)):
        if short in (f"{prefix}{a}" for a in _AXES):
            return revolute, np.array(_AXES[short[-1]])
    if short in ("JointModelRevoluteUnaligned", "JointModelPrismaticUnaligned"):
        axis = np.asarray(jmodel.extract().axis, dtype=float).ravel()  # type: ignore[attr-defined]
        revolute = short.startswith("JointModelRevolute")
        # Pinocchio scales a prismatic joint's motion by its axis as stored, unit or not.
        return revolute, axis / np.linalg.norm(axis) if revolute else axis
    raise ModelError(
        f"joint {name!r} has type {short}: the spatial-algebra source supports revolute "
        "(RX, RY, RZ, RevoluteUnaligned), prismatic (PX, PY, PZ, PrismaticUnaligned) and "
        "composites of those")


def flatten(model: pin.Model) -> KinematicTree:
    """Unroll a Pinocchio model into elementary 1-DoF joints.

    Args:
        model: The numeric model (nq = nv: no quaternion or unbounded joints).

    Raises:
        ModelError: Naming the first joint whose type is not supported.
    """
    joints: list[ElementaryJoint] = []
    body_of: dict[int, int] = {}
    zero3, zero33 = np.zeros(3), np.zeros((3, 3))
    for jid in range(1, model.njoints):
        jm = model.joints[jid]
        name = model.names[jid]
        parent = body_of[model.parents[jid]] if model.parents[jid] > 0 else -1
        placement = model.jointPlacements[jid]
        if jm.shortname() == "JointModelComposite":
            subs = list(jm.extract().joints)
            sub_places = list(jm.extract().jointPlacements)
            names = [f"{name}[{k}]" for k in range(len(subs))]
        else:
            subs, sub_places, names = [jm], [pin.SE3.Identity()], [name]
        rot, trans = placement.rotation, placement.translation
        idx = jm.idx_v
        for k, (sub, sub_place, sub_name) in enumerate(zip(subs, sub_places, names, strict=True)):
            if sub.nv != 1 or sub.nq != 1:
                raise ModelError(f"joint {sub_name!r} has type {sub.shortname()} with nq = "
                                 f"{sub.nq}, nv = {sub.nv}: only 1-DoF joints are supported")
            revolute, axis = _axis_of(sub, sub_name)
            m = pin.SE3(rot, trans) * sub_place
            last = k == len(subs) - 1
            inertia = model.inertias[jid]
            joints.append(ElementaryJoint(
                name=sub_name, parent=parent, rotation=np.array(m.rotation),
                translation=np.array(m.translation), axis=axis, revolute=revolute,
                index=idx + k, mass=float(inertia.mass) if last else 0.0,
                lever=np.array(inertia.lever) if last else zero3,
                inertia=np.array(inertia.inertia) if last else zero33,
                pin_joint=jid if last else -1))
            parent = len(joints) - 1
            rot, trans = np.eye(3), np.zeros(3)
        body_of[jid] = len(joints) - 1
    return KinematicTree(tuple(joints), body_of, np.array(model.gravity.linear, dtype=float))
