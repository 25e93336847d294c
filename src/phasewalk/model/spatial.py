"""Symbolic rigid-body dynamics from the numeric Pinocchio model, in CasADi SX.

Used when ``pinocchio.casadi`` is not importable (the ``pin`` wheels). Every quantity is
written in the world frame with Featherstone's spatial vectors ordered as Pinocchio orders
them: motions (v, ω) and forces (f, n), both at the world origin.

- Forward kinematics: ⁰M_e = ⁰M_λ(e) · M_e^placement · exp(S_e q_e).
- Jacobians: column j of a point's Jacobian is (S_lin + S_ang × p, S_ang) for every joint j
  supporting the point.
- Mass matrix (CRBA): M_ji = S_jᵀ I^c_i S_i for j supporting i, with I^c_i the composite world
  inertia of the subtree of i.
- Nonlinear effects (RNEA with v̇ = 0): v_e = v_λ + S_e q̇_e, a_e = a_λ + (v_e × S_e) q̇_e,
  a_0 = -g, f_e = I_e a_e + v_e ×* I_e v_e, τ_e = S_eᵀ Σ_{subtree} f.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin

from phasewalk.model.tree import KinematicTree, flatten

__all__ = ["SpatialAlgebraSource"]


def _skew(w: ca.SX) -> ca.SX:
    return ca.vertcat(ca.horzcat(0, -w[2], w[1]), ca.horzcat(w[2], 0, -w[0]),
                      ca.horzcat(-w[1], w[0], 0))


def _axis_rotation(axis: np.ndarray, angle: ca.SX) -> ca.SX:
    """Rodrigues' formula for a numeric unit axis (exact zeros stay structural)."""
    k = ca.DM(_skew_np(axis))
    return ca.DM.eye(3) + ca.sin(angle) * k + (1 - ca.cos(angle)) * (k @ k)


def _skew_np(w: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def _motion_cross(a: ca.SX, b: ca.SX) -> ca.SX:
    return ca.vertcat(ca.cross(a[3:], b[:3]) + ca.cross(a[:3], b[3:]), ca.cross(a[3:], b[3:]))


def _force_cross(a: ca.SX, f: ca.SX) -> ca.SX:
    return ca.vertcat(ca.cross(a[3:], f[:3]), ca.cross(a[3:], f[3:]) + ca.cross(a[:3], f[:3]))


class SpatialAlgebraSource:
    """Symbolic kinematics and dynamics built from a numeric ``pinocchio.Model``.

    Args:
        model: The numeric model; its joints must be revolute, prismatic or composites of those.

    Raises:
        ModelError: If a joint type is not supported (the message names the joint and type).
    """

    name = "spatial_algebra"

    def __init__(self, model: pin.Model) -> None:
        self._model = model
        self._tree: KinematicTree = flatten(model)

    def _poses(self, q: ca.SX) -> list[tuple[ca.SX, ca.SX]]:
        poses: list[tuple[ca.SX, ca.SX]] = []
        for e in self._tree.joints:
            r0, p0 = ca.DM(e.rotation), ca.DM(e.translation)
            if e.parent >= 0:
                pr, pp = poses[e.parent]
                r0, p0 = pr @ r0, pp + pr @ p0
            if e.revolute:
                poses.append((r0 @ _axis_rotation(e.axis, q[e.index]), p0))
            else:
                poses.append((r0, p0 + r0 @ ca.DM(e.axis) * q[e.index]))
        return poses

    def _subspaces(self, poses: list[tuple[ca.SX, ca.SX]]) -> list[ca.SX]:
        out = []
        for e, (r, p) in zip(self._tree.joints, poses, strict=True):
            w = r @ ca.DM(e.axis)
            out.append(ca.vertcat(ca.cross(p, w), w) if e.revolute
                       else ca.vertcat(w, ca.SX.zeros(3)))
        return out

    def _world_inertia(self, e: int, pose: tuple[ca.SX, ca.SX]) -> ca.SX:
        j = self._tree.joints[e]
        r, p = pose
        c = p + r @ ca.DM(j.lever)
        ic = r @ ca.DM(j.inertia) @ r.T
        cx = _skew(c)
        m = j.mass
        return ca.vertcat(ca.horzcat(m * ca.SX.eye(3), -m * cx),
                          ca.horzcat(m * cx, ic - m * (cx @ cx)))

    def frame_pose(self, q: ca.SX, frame_id: int) -> tuple[ca.SX, ca.SX]:
        """World rotation (3×3) and position (3) [m] of a Pinocchio frame."""
        frame = self._model.frames[frame_id]
        if frame.parentJoint == 0:
            return ca.SX(frame.placement.rotation), ca.SX(frame.placement.translation)
        r, p = self._poses(q)[self._tree.body_of_pin_joint[frame.parentJoint]]
        return r @ ca.DM(frame.placement.rotation), p + r @ ca.DM(frame.placement.translation)

    def frame_jacobian(self, q: ca.SX, frame_id: int) -> ca.SX:
        """6×nv Jacobian of a frame, LOCAL_WORLD_ALIGNED: rows (ṗ [m/s], ω [rad/s])."""
        frame = self._model.frames[frame_id]
        jac = ca.SX.zeros(6, self._model.nv)
        if frame.parentJoint == 0:
            return jac
        poses = self._poses(q)
        subspaces = self._subspaces(poses)
        _, p = self.frame_pose(q, frame_id)
        for e in self._tree.support(self._tree.body_of_pin_joint[frame.parentJoint]):
            s = subspaces[e]
            jac[:, self._tree.joints[e].index] = ca.vertcat(s[:3] + ca.cross(s[3:], p), s[3:])
        return jac

    def mass_matrix(self, q: ca.SX) -> ca.SX:
        """Joint-space inertia matrix M(q), nv×nv [kg, kg·m, kg·m²]."""
        poses = self._poses(q)
        subspaces = self._subspaces(poses)
        joints = self._tree.joints
        composite = [self._world_inertia(e, poses[e]) for e in range(len(joints))]
        for e in reversed(range(len(joints))):
            if joints[e].parent >= 0:
                composite[joints[e].parent] = composite[joints[e].parent] + composite[e]
        mass = ca.SX.zeros(self._model.nv, self._model.nv)
        for i in range(len(joints)):
            force = composite[i] @ subspaces[i]
            for j in self._tree.support(i):
                value = ca.dot(subspaces[j], force)
                mass[joints[j].index, joints[i].index] = value
                mass[joints[i].index, joints[j].index] = value
        return mass

    def nonlinear_effects(self, q: ca.SX, v: ca.SX) -> ca.SX:
        """Coriolis, centrifugal and gravity terms h(q, v) [N, N·m]."""
        poses = self._poses(q)
        subspaces = self._subspaces(poses)
        joints = self._tree.joints
        gravity = ca.vertcat(-ca.DM(self._tree.gravity), ca.DM.zeros(3))
        vel: list[ca.SX] = []
        acc: list[ca.SX] = []
        forces: list[ca.SX] = []
        for e, j in enumerate(joints):
            vp = vel[j.parent] if j.parent >= 0 else ca.SX.zeros(6)
            ap = acc[j.parent] if j.parent >= 0 else gravity
            ve = vp + subspaces[e] * v[j.index]
            ae = ap + _motion_cross(ve, subspaces[e]) * v[j.index]
            vel.append(ve)
            acc.append(ae)
            inertia = self._world_inertia(e, poses[e])
            forces.append(inertia @ ae + _force_cross(ve, inertia @ ve))
        tau = ca.SX.zeros(self._model.nv)
        for e in reversed(range(len(joints))):
            if joints[e].parent >= 0:
                forces[joints[e].parent] = forces[joints[e].parent] + forces[e]
            tau[joints[e].index] = ca.dot(subspaces[e], forces[e])
        return tau

    def center_of_mass(self, q: ca.SX) -> ca.SX:
        """Whole-body centre of mass in the world frame [m]."""
        poses = self._poses(q)
        total, moment = 0.0, ca.SX.zeros(3)
        for j, (r, p) in zip(self._tree.joints, poses, strict=True):
            if j.mass > 0.0:
                total += j.mass
                moment = moment + j.mass * (p + r @ ca.DM(j.lever))
        return moment / total
