r"""MuJoCo as phasewalk's second physics engine: real feet on a compliant ground.

The model is :func:`phasewalk.sim.mjcf.build_mjcf` of the problem's URDF, foot and footholds:
feet with mass on three ankle hinges each, box soles in soft contact with a terrain of steps.
qpos / qvel of the base and leg joints are phasewalk's q / v; the six ankle angles are the
engine's own.

Inputs. Every physics step (``sim_step``) the engine writes generalized forces:

- the hip and knee torques τ on their hinges;
- the stance ankle: phasewalk's τ_ankle is the moment of the ground on the stance shank (world
  frame). A motor torque τ_j on ankle hinge j (world axis a_j) acts −τ_j a_j on the shank and
  +τ_j a_j on the foot, so the internal moment −T on the shank / +T on the foot with
  T = −τ_ankle is τ_j = a_j·T = −a_j·τ_ankle; the ground then carries it through the sole
  (``tests/test_mujoco_engine.py`` checks sign and frame against Pinocchio with the foot held);
- the swing ankle is held by a stiff servo keeping the sole level and facing +x (the plan's
  foot orientation): the moment T = −k_p θ − k_d ω_foot on the foot (θ the rotation vector of
  the foot's world rotation, small-angle form; ω_foot its angular velocity), τ_j = a_j·T. The
  defaults k_p = 10 N·m/rad, k_d = 0.1 N·m·s/rad hold the 0.3 kg foot within a few mrad.

The axes a_j are taken after ``mj_step1`` of the same step, so the world-frame moment is held
exactly over the control period, as the Pinocchio engine holds it.

Events. A touchdown is the swing sole's first contact with the terrain (found by the collision
pass at the start of a physics step, so to within one step) after it has left the ground and risen ``GUARD_ARM`` above both the ground it lifted off and the landing foothold's
height (a lift-off foot that scuffs its own patch is not landing); the impact is MuJoCo's own
(it resolves over the contact time constant), so :meth:`MujocoEngine.land` only swaps the
stance. A stance foot tilted more than ``max_foot_tilt`` from level has tipped over its edge,
one moved more than ``max_foot_slip`` from where it landed has slipped: both end the run.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from phasewalk.model.biped import Biped
from phasewalk.model.layout import LEG_JOINTS, BipedFrame
from phasewalk.problem import Stance
from phasewalk.sim.engine import GUARD_ARM, Landing
from phasewalk.sim.mjcf import ANKLE_AXES, BASE_JOINTS, MjcfOptions, build_mjcf

__all__ = ["MujocoEngine", "MujocoSettings"]


@dataclass(frozen=True, slots=True)
class MujocoSettings:
    """The MuJoCo engine's own numbers.

    Attributes:
        swing_kp: Swing-ankle servo stiffness [N·m/rad].
        swing_kd: Swing-ankle servo damping [N·m·s/rad].
        max_foot_tilt: Stance-sole tilt from level that counts as tipping over [rad].
        max_foot_slip: Horizontal stance-ankle travel from its landing point that counts as
            slipping [m].
    """

    swing_kp: float = 10.0
    swing_kd: float = 0.1
    max_foot_tilt: float = 0.3
    max_foot_slip: float = 0.03


def _rotvec_small(r: np.ndarray) -> np.ndarray:
    """sin θ · axis of a rotation matrix (the rotation vector for small θ)."""
    return 0.5 * np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])


class MujocoEngine:
    """The MuJoCo engine (module docstring).

    Args:
        biped: The robot (its URDF and foot build the model).
        footholds: Foothold positions (x, y, z) of the terrain [m] (N×3).
        options: Step, friction, contact time constant, cone.
        settings: Swing servo and failure thresholds.
    """

    name = "mujoco"
    rigid_contact = False

    def __init__(self, biped: Biped, footholds: np.ndarray, options: MjcfOptions,
                 settings: MujocoSettings | None = None) -> None:
        self.biped = biped
        self.settings = settings if settings is not None else MujocoSettings()
        self.xml = build_mjcf(biped.urdf, biped.foot, np.asarray(footholds, float), options)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(self.model)
        m = self.model
        names = [*BASE_JOINTS, *(f"{s.value}_{j}" for s in Stance for j in LEG_JOINTS)]
        jid = [m.joint(n).id for n in names]
        self.qpos_idx = np.array([m.jnt_qposadr[j] for j in jid])
        self.dof_idx = np.array([m.jnt_dofadr[j] for j in jid])
        self.leg_dofs = self.dof_idx[6:]
        self.ankle_joint = {s: np.array([m.joint(f"{BipedFrame.ankle(s).value}_{a}").id
                                         for a in ANKLE_AXES]) for s in Stance}
        self.ankle_dof = {s: np.array([m.jnt_dofadr[j] for j in self.ankle_joint[s]])
                          for s in Stance}
        self.ankle_qpos = {s: np.array([m.jnt_qposadr[j] for j in self.ankle_joint[s]])
                           for s in Stance}
        self.foot_body = {s: m.body(BipedFrame.ankle(s).value).id for s in Stance}
        self.sole = {s: m.geom(f"{BipedFrame.ankle(s).value}_sole").id for s in Stance}
        self.site = {s: m.site(BipedFrame.ankle(s).value).id for s in Stance}
        self.stance = Stance.LEFT
        self.armed = False
        self.anchor = np.zeros(3)
        self.lift_height = 0.0
        self._vel6 = np.zeros(6)
        self._cf = np.zeros(6)
        self._fresh = True

    # -- state ---------------------------------------------------------------------------
    @property
    def t(self) -> float:
        """Simulation time [s]."""
        return float(self.data.time)

    @property
    def q(self) -> np.ndarray:
        """phasewalk's q (12)."""
        return self.data.qpos[self.qpos_idx].copy()

    @property
    def v(self) -> np.ndarray:
        """phasewalk's v (12)."""
        return self.data.qvel[self.dof_idx].copy()

    def reset(self, t: float, q: np.ndarray, v: np.ndarray, stance: Stance,
              anchor: np.ndarray) -> None:
        """(q, v) with both soles level and facing +x, not rotating."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.time = t
        d.qpos[self.qpos_idx] = q
        d.qvel[self.dof_idx] = v
        mujoco.mj_kinematics(m, d)
        for side in Stance:
            # The foot body's rotation is R_shank R_z(a) R_y(b) R_x(c); level means R = I.
            r = d.xmat[self.foot_body[side]].reshape(3, 3)
            cur = d.qpos[self.ankle_qpos[side]].copy()
            # R_shank = r R_ankle(cur)ᵀ, so level needs R_ankle = R_shankᵀ = R_ankle(cur) rᵀ.
            d.qpos[self.ankle_qpos[side]] = _zyx_angles(_zyx_matrix(cur) @ r.T)
        mujoco.mj_forward(m, d)
        jac = np.zeros((3, m.nv))
        for side in Stance:
            mujoco.mj_jacBody(m, d, None, jac, self.foot_body[side])
            cols = self.ankle_dof[side]
            others = np.setdiff1d(np.arange(m.nv), cols)
            d.qvel[cols] = np.linalg.solve(jac[:, cols], -jac[:, others] @ d.qvel[others])
        mujoco.mj_forward(m, d)
        self.stance = stance
        self.armed = False
        self.anchor = np.array(anchor, float)
        self.lift_height = float(d.site_xpos[self.site[stance.other]][2])
        self._fresh = True

    def set_velocity(self, v: np.ndarray) -> None:
        """See :meth:`~phasewalk.sim.engine.Engine.set_velocity` (ankle rates unchanged)."""
        self.data.qvel[self.dof_idx] = v
        mujoco.mj_forward(self.model, self.data)
        self._fresh = True

    def ankle(self, side: Stance) -> tuple[np.ndarray, np.ndarray]:
        """World position [m] and velocity [m/s] of one ankle point (the sole's centre)."""
        m, d = self.model, self.data
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, self.site[side], self._vel6, 0)
        return d.site_xpos[self.site[side]].copy(), self._vel6[3:].copy()

    def foot_rotation(self, side: Stance) -> np.ndarray:
        """World rotation of one foot (3×3)."""
        return self.data.xmat[self.foot_body[side]].reshape(3, 3).copy()

    # -- stepping ------------------------------------------------------------------------
    def _apply(self, tau: np.ndarray, tau_ankle: np.ndarray) -> None:
        m, d, s = self.model, self.data, self.settings
        d.qfrc_applied[:] = 0.0
        d.qfrc_applied[self.leg_dofs] = tau
        stance, swing = self.stance, self.stance.other
        axes = d.xaxis[self.ankle_joint[stance]]
        d.qfrc_applied[self.ankle_dof[stance]] = -axes @ tau_ankle
        body = self.foot_body[swing]
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, body, self._vel6, 0)
        moment = (-s.swing_kp * _rotvec_small(d.xmat[body].reshape(3, 3))
                  - s.swing_kd * self._vel6[:3])
        d.qfrc_applied[self.ankle_dof[swing]] = d.xaxis[self.ankle_joint[swing]] @ moment

    def _touching(self, side: Stance) -> bool:
        d, g = self.data, self.sole[side]
        for i in range(d.ncon):
            c = d.contact[i]
            if c.geom1 == g or c.geom2 == g:
                return True
        return False

    def advance(self, tau: np.ndarray, tau_ankle: np.ndarray, until: float,
                landing_height: float) -> bool:
        """Physics steps to ``until``; stops at the start of the step whose collision pass
        first finds the swing sole on the terrain (armed as in the module docstring)."""
        m, d = self.model, self.data
        tau = np.asarray(tau, float)
        tau_ankle = np.asarray(tau_ankle, float)
        swing = self.stance.other
        while d.time < until - 1e-9:
            mujoco.mj_step1(m, d)  # kinematics, collisions and constraints of this state
            touching = self._touching(swing)
            if self.armed and touching:
                self._fresh = False  # the contact forces of this state are not solved yet
                return True
            clear = d.site_xpos[self.site[swing]][2] - max(landing_height, self.lift_height)
            if not touching and clear > GUARD_ARM:
                self.armed = True
            self._apply(tau, tau_ankle)
            mujoco.mj_step2(m, d)
            self._fresh = True
            if self.armed and d.time >= until - 1e-9:
                # the interval's end state: a contact that began in its last step is this
                # tick's touchdown (not the next interval's first, which would log a tick of
                # the old stance at the touchdown instant)
                mujoco.mj_kinematics(m, d)
                mujoco.mj_collision(m, d)
                self._fresh = False
                if self._touching(swing):
                    return True
        return False

    def land(self) -> Landing:
        """MuJoCo resolves the impact itself: only the stance swaps."""
        v = self.v
        landing = self.stance.other
        ankle, _ = self.ankle(landing)
        self.lift_height = float(self.ankle(self.stance)[0][2])  # the new swing foot
        self.stance = landing
        self.armed = False
        self.anchor = ankle.copy()
        return Landing(v, v.copy(), np.zeros(3), ankle)

    def ground_wrench(self, tau: np.ndarray, tau_ankle: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
        """The measured contact wrench on the stance sole, about its ankle point."""
        m, d = self.model, self.data
        if not self._fresh:
            mujoco.mj_forward(m, d)  # solve this state's contact forces under the last inputs
            self._fresh = True
        g = self.sole[self.stance]
        ankle = d.site_xpos[self.site[self.stance]]
        forces, arms = [], []
        for i in range(d.ncon):
            c = d.contact[i]
            if c.geom1 != g and c.geom2 != g:
                continue
            mujoco.mj_contactForce(m, d, i, self._cf)
            f = c.frame.reshape(3, 3).T @ self._cf[:3]
            # the force acts on geom2 along the normal from geom1
            forces.append(-f if c.geom1 == g else f)
            arms.append(c.pos - ankle)
        if not forces:
            return np.zeros(3), np.zeros(3)
        f, a = np.array(forces), np.array(arms)
        moment = np.array([(a[:, 1] * f[:, 2] - a[:, 2] * f[:, 1]).sum(),
                           (a[:, 2] * f[:, 0] - a[:, 0] * f[:, 2]).sum(),
                           (a[:, 0] * f[:, 1] - a[:, 1] * f[:, 0]).sum()])
        return f.sum(axis=0), moment

    def failure(self) -> str:
        """A stance foot tipped over its edge or slipped (module docstring)."""
        s = self.settings
        r = self.foot_rotation(self.stance)
        tilt = float(np.arccos(np.clip(r[2, 2], -1.0, 1.0)))
        if tilt > s.max_foot_tilt:
            return f"stance foot tips over its edge (sole tilted {tilt:.3f} rad)"
        pos, _ = self.ankle(self.stance)
        slip = float(np.hypot(*(pos[:2] - self.anchor[:2])))
        if slip > s.max_foot_slip:
            return f"stance foot slips ({slip:.3f} m from where it landed)"
        return ""


def _zyx_matrix(a: np.ndarray) -> np.ndarray:
    cz, sz = np.cos(a[0]), np.sin(a[0])
    cy, sy = np.cos(a[1]), np.sin(a[1])
    cx, sx = np.cos(a[2]), np.sin(a[2])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    return rz @ ry @ rx


def _zyx_angles(r: np.ndarray) -> np.ndarray:
    """(a, b, c) with R = R_z(a) R_y(b) R_x(c)."""
    return np.array([np.arctan2(r[1, 0], r[0, 0]), -np.arcsin(np.clip(r[2, 0], -1, 1)),
                     np.arctan2(r[2, 1], r[2, 2])])
