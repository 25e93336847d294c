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

Both ankle moments go in as the couples they are (``xfrc_applied``: +T on the foot, −T on
the shank), which MuJoCo maps to exactly τ_j = a_j·T with the axes of each step, so the
world-frame moment is held exactly over the control period, as the Pinocchio engine holds it.

Events. A touchdown is the swing sole's first contact with the terrain (found by the collision
pass at the start of a physics step, so to within one step) after it has left the ground and
risen ``GUARD_ARM`` above both the ground it lifted off and the landing foothold's height (a
lift-off foot that scuffs its own patch is not landing); the impact is MuJoCo's own (it
resolves over the contact time constant), so :meth:`MujocoEngine.land` only swaps the stance.
A stance foot tilted more than ``max_foot_tilt`` from level has tipped over its edge, one
moved more than ``max_foot_slip`` from where it landed has slipped: both end the run.
"""

from __future__ import annotations

import math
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
        self.shank_body = {s: int(m.body_parentid[self.foot_body[s]]) for s in Stance}
        self.sole = {s: m.geom(f"{BipedFrame.ankle(s).value}_sole").id for s in Stance}
        self.site = {s: m.site(BipedFrame.ankle(s).value).id for s in Stance}
        self.stance = Stance.LEFT
        self.armed = False
        self.anchor = np.zeros(3)
        self.lift_height = 0.0
        self._vel6 = np.zeros(6)
        self._current = True  # the kinematics, collisions and constraints are the state's
        self._touch: bool | None = None  # the swing sole's contact in them, once looked up
        self._wrench: tuple[np.ndarray, np.ndarray] | None = None
        # views into MjData (its buffers stay put) and per-side ids, read every physics step
        d = self.data
        self._qfrc, self._xfrc = d.qfrc_applied, d.xfrc_applied
        self._xmat, self._cvel, self._sites = d.xmat, d.cvel, d.site_xpos
        self._ids = {s: (self.foot_body[s], self.shank_body[s], self.sole[s], self.site[s],
                         int(m.body_rootid[self.foot_body[s]])) for s in Stance}

    # -- state ---------------------------------------------------------------------------
    @property
    def t(self) -> float:
        """Simulation time [s]."""
        return float(self.data.time)

    @property
    def q(self) -> np.ndarray:
        """phasewalk's q (12) (a copy; ``take`` is the cheapest gather numpy has)."""
        return self.data.qpos.take(self.qpos_idx)

    @property
    def v(self) -> np.ndarray:
        """phasewalk's v (12) (a copy)."""
        return self.data.qvel.take(self.dof_idx)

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
        self._current, self._touch, self._wrench = True, None, None

    def set_velocity(self, v: np.ndarray) -> None:
        """See :meth:`~phasewalk.sim.engine.Engine.set_velocity` (ankle rates unchanged)."""
        self.data.qvel[self.dof_idx] = v
        mujoco.mj_forward(self.model, self.data)
        self._current, self._touch, self._wrench = True, None, None

    def ankle(self, side: Stance) -> tuple[np.ndarray, np.ndarray]:
        """World position [m] and velocity [m/s] of one ankle point (the sole's centre)."""
        m, d = self.model, self.data
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, self.site[side], self._vel6, 0)
        return d.site_xpos[self.site[side]].copy(), self._vel6[3:].copy()

    def foot_rotation(self, side: Stance) -> np.ndarray:
        """World rotation of one foot (3×3)."""
        return self.data.xmat[self.foot_body[side]].reshape(3, 3).copy()

    # -- stepping ------------------------------------------------------------------------
    def _hold(self, tau: np.ndarray, tau_ankle: np.ndarray) -> None:
        """The inputs held over a control period: τ on the leg hinges, and the stance-ankle
        moment as the couple it is (−T on the shank, +T on the foot, T = −τ_ankle, world
        frame), which MuJoCo maps to τ_j = a_j·T on the ankle hinges with the axes of each
        step (the shank-side and foot-side terms of every joint above the ankle cancel)."""
        self._qfrc.put(self.leg_dofs, tau)  # (put: a scatter without fancy indexing's cost)
        foot, shank = self._ids[self.stance][:2]
        np.negative(tau_ankle, out=self._xfrc[foot, 3:])
        self._xfrc[shank, 3:] = tau_ankle

    def _servo(self, swing: Stance) -> None:
        """The swing-ankle servo's couple for this step's state (module docstring)."""
        s = self.settings
        foot, shank = self._ids[swing][:2]
        r, w = self._xmat[foot], self._cvel[foot]  # cvel[:3]: the foot's world angular rate
        kp, kd = 0.5 * s.swing_kp, s.swing_kd  # T = −k_p sinθ·axis − k_d ω
        r0, r1, r2, r3, _, r5, r6, r7, _ = r.tolist()
        w0, w1, w2 = w[:3].tolist()
        mx = -kp * (r7 - r5) - kd * w0
        my = -kp * (r2 - r6) - kd * w1
        mz = -kp * (r3 - r1) - kd * w2
        self._xfrc[foot, 3:] = (mx, my, mz)
        self._xfrc[shank, 3:] = (-mx, -my, -mz)

    def _touching(self, side: Stance) -> bool:
        d = self.data  # (plain lists: numpy's per-call cost dominates for a few contacts)
        return d.ncon > 0 and self._ids[side][2] in d.contact.geom.ravel().tolist()

    def advance(self, tau: np.ndarray, tau_ankle: np.ndarray, until: float,
                landing_height: float) -> bool:
        """Physics steps to ``until``; stops at the start of the step whose collision pass
        first finds the swing sole on the terrain (armed as in the module docstring).

        Per step: ``mj_step1`` (kinematics, collisions, constraints of the state; skipped when
        they are current), the touchdown check, the swing servo, ``mj_step2``. After the last
        step the contact wrench its solve found is kept (what :meth:`ground_wrench` reports:
        the forces of the interval's last 0.5 ms step), then ``mj_step1`` of the end state
        gives its collisions — a contact that began in the last step is this tick's
        touchdown, not the next interval's first, which would log a tick of the old stance at
        the touchdown instant — and the next interval's first step reuses them."""
        m, d = self.model, self.data
        self._hold(tau, tau_ankle)
        swing = self.stance.other
        height = self._sites[self._ids[swing][3]]
        floor = max(landing_height, self.lift_height) + GUARD_ARM
        end = until - 1e-9
        stepped = False
        while d.time < end:
            if not self._current:
                mujoco.mj_step1(m, d)
                self._current = True
            if self.armed:
                if self._swing_touching(swing):
                    self._wrench = None  # this state's forces are not solved yet
                    return True
            elif height[2] > floor and not self._swing_touching(swing):
                self.armed = True
            self._servo(swing)
            mujoco.mj_step2(m, d)
            self._current, self._touch, stepped = False, None, True
        if stepped:
            self._wrench = self._solved_wrench()
            mujoco.mj_step1(m, d)
            self._current = True
        if self.armed and self._swing_touching(swing):
            self._wrench = None
            return True
        return False

    def _swing_touching(self, swing: Stance) -> bool:
        """Whether the swing sole touches the terrain in the current collisions (kept until
        the state changes)."""
        if self._touch is None:
            self._touch = self._touching(swing)
        return self._touch

    def land(self) -> Landing:
        """MuJoCo resolves the impact itself: only the stance swaps."""
        v = self.v
        landing = self.stance.other
        ankle, _ = self.ankle(landing)
        self.lift_height = float(self.ankle(self.stance)[0][2])  # the new swing foot
        self.stance = landing
        self.armed = False
        self._touch = None  # the other sole swings now
        self.anchor = ankle.copy()
        return Landing(v, v.copy(), np.zeros(3), ankle)

    def ground_wrench(self, tau: np.ndarray, tau_ankle: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
        """The measured contact wrench on the stance foot, about its ankle point: that of the
        last physics step's solve (:meth:`advance`), or, after a touchdown, a reset or a
        velocity change, the current state's under the inputs held up to it."""
        if self._wrench is None:
            mujoco.mj_forward(self.model, self.data)
            self._current = True
            self._wrench = self._solved_wrench()
        force, moment = self._wrench
        return force.copy(), moment.copy()

    def _solved_wrench(self) -> tuple[np.ndarray, np.ndarray]:
        """The stance foot's contact wrench from the last constraint solve, about its ankle
        point: ``mj_rnePostConstraint`` sums the contact forces into the foot's external
        wrench, less the ankle couple the engine itself applies there."""
        m, d = self.model, self.data
        foot, _, _, site, root = self._ids[self.stance]
        mujoco.mj_rnePostConstraint(m, d)
        # (moment about the tree's CoM, force), world frame; the arm from the ankle to there
        mx, my, mz, fx, fy, fz = d.cfrc_ext[foot].tolist()
        ax, ay, az = (d.subtree_com[root] - self._sites[site]).tolist()
        tx, ty, tz = self._xfrc[foot, 3:].tolist()
        return (np.array([fx, fy, fz]),
                np.array([mx - tx + ay * fz - az * fy, my - ty + az * fx - ax * fz,
                          mz - tz + ax * fy - ay * fx]))

    def failure(self) -> str:
        """A stance foot tipped over its edge or slipped (module docstring)."""
        s = self.settings
        foot, _, _, site, _ = self._ids[self.stance]
        tilt = math.acos(max(-1.0, min(1.0, float(self._xmat[foot][8]))))
        if tilt > s.max_foot_tilt:
            return f"stance foot tips over its edge (sole tilted {tilt:.3f} rad)"
        x, y, _ = self._sites[site].tolist()
        slip = math.hypot(x - float(self.anchor[0]), y - float(self.anchor[1]))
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
