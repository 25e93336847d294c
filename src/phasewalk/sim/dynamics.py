r"""Numeric stance-constrained dynamics for the simulator: Pinocchio, Baumgarte, RK4.

In single support the stance ankle is a 3D point contact (``model/contact.py``):

    [M, −J_pᵀ; J_p, 0] [v̇; f] = [Sᵀτ + J_ωᵀτ_ankle − h; −J̇_p v − 2α J_p v − β² (p_a − p̄_a)],

the last two terms being Baumgarte's drift stabilization: an integrator only keeps
J_p v̇ + J̇_p v = 0, so the ankle position p_a and velocity J_p v drift from the anchor p̄_a
(where the foot was placed) and 0 by the truncation error; the terms make that error obey
ë + 2α ė + β² e = 0 (critically damped for α = β; the defaults 20 1/s give a 50 ms time
constant, slow against the RK4 step and fast against a step). With a consistent initial state
the error is O(h⁴) per step, so the terms do practically no work and the energy test holds.

M, h, J_p and J̇_p v come from Pinocchio's numeric ``computeAllTerms`` and frame Jacobian /
classical acceleration, and the KKT system is solved by Pinocchio's contact
``forwardDynamics`` (:meth:`phasewalk.model.numeric.NumericModel.stance_dynamics`, the one home
of the numeric assembly), with one workspace reused across calls.

:func:`build_rk4_step` is the same RK4 step (Baumgarte terms included) as one CasADi Function
of the symbolic model, with the swing ankle's position and velocity at the step's end for the
guard; generated as C (``phasewalk.bench.tick``) and given to :class:`StanceDynamics` as
``steps``, a sub-step of the engine is one native call instead of about 27 Pinocchio calls
from Python.
"""

from __future__ import annotations

from collections.abc import Mapping

import casadi as ca
import numpy as np

from phasewalk.exceptions import SimulationError
from phasewalk.model.biped import Biped
from phasewalk.model.layout import ACTUATED, BipedFrame
from phasewalk.model.numeric import NumericModel
from phasewalk.problem import Stance

__all__ = ["BAUMGARTE", "StanceDynamics", "build_rk4_step", "generated_rk4_steps"]

_STEP_OUTPUTS = ("q1", "v1", "vdot", "force", "swing_pos", "swing_vel")

BAUMGARTE = 20.0
"""Default α = β of the drift stabilization [1/s]."""


def build_rk4_step(biped: Biped, stance: Stance) -> ca.Function:
    """``rk4_<stance>(q, v, tau[6], tau_ankle[3], anchor[3], dt, alpha, beta) -> (q1, v1,
    vdot, force, swing_pos, swing_vel)``: one RK4 step of :meth:`StanceDynamics.rk4` [s, 1/s],
    the acceleration and ground force at its start [m/s², rad/s²; N] and the swing ankle's
    world position [m] and velocity [m/s] at its end. The stance KKT system is solved by its
    Schur complement on M (Cholesky).
    """
    q, v = biped.symbols()
    tau, tau_ankle = ca.SX.sym("tau", 6), ca.SX.sym("tau_ankle", 3)
    anchor = ca.SX.sym("anchor", 3)
    alpha, beta = ca.SX.sym("alpha"), ca.SX.sym("beta")
    m = biped.mass_matrix()(q)
    h = biped.nonlinear_effects()(q, v)
    jp, jdp, jw = biped.stance_constraint(stance)(q, v)
    pos = biped.frame_kinematics(BipedFrame.ankle(stance))(q, v)[0]
    gen = jw.T @ tau_ankle
    gen[ACTUATED] += tau
    drift = jdp + 2.0 * alpha * (jp @ v) + beta ** 2 * (pos - anchor)
    chol = ca.chol(m)  # M = RᵀR: two triangular solves instead of a dense one
    sol = ca.solve(chol, ca.solve(chol.T, ca.horzcat(gen - h, jp.T)))
    lam = ca.solve(jp @ sol[:, 1:], -drift - jp @ sol[:, 0])
    vdot = sol[:, 0] + sol[:, 1:] @ lam
    dyn = ca.Function(f"stance_accel_{stance.value}",
                      [q, v, tau, tau_ankle, anchor, alpha, beta], [vdot, lam], {"cse": True})
    qm, vm = ca.MX.sym("q", 12), ca.MX.sym("v", 12)
    um, uam = ca.MX.sym("tau", 6), ca.MX.sym("tau_ankle", 3)
    am, dtm = ca.MX.sym("anchor", 3), ca.MX.sym("dt")
    alm, bem = ca.MX.sym("alpha"), ca.MX.sym("beta")

    def f(qq: ca.MX, vv: ca.MX) -> tuple[ca.MX, ca.MX]:
        out = dyn(qq, vv, um, uam, am, alm, bem)
        return out[0], out[1]

    a1, force = f(qm, vm)
    half = 0.5 * dtm
    q2, v2 = qm + half * vm, vm + half * a1
    a2, _ = f(q2, v2)
    q3, v3 = qm + half * v2, vm + half * a2
    a3, _ = f(q3, v3)
    q4, v4 = qm + dtm * v3, vm + dtm * a3
    a4, _ = f(q4, v4)
    q1 = qm + dtm / 6.0 * (vm + 2.0 * v2 + 2.0 * v3 + v4)
    v1 = vm + dtm / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
    swing = biped.frame_kinematics(BipedFrame.ankle(stance.other))
    s_pos, _, s_jac, _ = swing(q1, v1)
    return ca.Function(f"rk4_{stance.value}", [qm, vm, um, uam, am, dtm, alm, bem],
                       [q1, v1, a1, force, s_pos, s_jac[:3, :] @ v1],
                       ["q", "v", "tau", "tau_ankle", "anchor", "dt", "alpha", "beta"],
                       ["q1", "v1", "vdot", "force", "swing_pos", "swing_vel"])


def generated_rk4_steps(biped: Biped) -> dict[Stance, ca.Function]:
    """:func:`build_rk4_step` of both stances, generated and compiled at -O3 (once per
    source, cached: ``phasewalk.codegen.cached_library``), loaded with ``casadi.external``.

    Raises:
        CodegenError: If generation or compilation fails.
    """
    from phasewalk.codegen import cached_library

    lib = cached_library([build_rk4_step(biped, s) for s in Stance], "phasewalk_rk4")
    return {s: lib.load(f"rk4_{s.value}") for s in Stance}


class StanceDynamics:
    """Single-support forward dynamics of the biped with one workspace.

    Args:
        biped: The robot.
        alpha: Baumgarte velocity gain α [1/s].
        beta: Baumgarte position gain β [1/s].
        steps: :func:`build_rk4_step` Functions per stance (e.g. generated twins); given, the
            RK4 steps, the step-with-guard of the engine and the force evaluation are one call
            each; None uses Pinocchio's numeric algorithms.
    """

    __slots__ = ("_bufs", "_io", "_numeric", "alpha",
                 "anchor", "beta", "biped", "stance", "steps")

    def __init__(self, biped: Biped, alpha: float = BAUMGARTE, beta: float = BAUMGARTE,
                 steps: Mapping[Stance, ca.Function] | None = None) -> None:
        self.steps = dict(steps) if steps is not None else None
        self._bufs: dict[Stance, tuple[object, object]] = {}
        self._io = {"q": np.zeros(12), "v": np.zeros(12), "tau": np.zeros(6),
                    "tau_ankle": np.zeros(3), "anchor": np.zeros(3), "dt": np.zeros(1),
                    "alpha": np.array([alpha]), "beta": np.array([beta]),
                    "q1": np.zeros(12), "v1": np.zeros(12), "vdot": np.zeros(12),
                    "force": np.zeros(3),
                    "swing_pos": np.zeros(3), "swing_vel": np.zeros(3)}
        if self.steps is not None:
            for stance, fn in self.steps.items():
                buf, ev = fn.buffer()
                for i, name in enumerate(fn.name_in()):
                    buf.set_arg(i, memoryview(self._io[name]))
                for i, name in enumerate(fn.name_out()):
                    buf.set_res(i, memoryview(self._io[name]))
                self._bufs[stance] = (buf, ev)
        self.biped = biped
        self.alpha = alpha
        self.beta = beta
        self._numeric = NumericModel(biped)
        self.stance = Stance.LEFT
        self.anchor = np.zeros(3)

    def set_stance(self, stance: Stance, anchor: np.ndarray) -> None:
        """Make ``stance`` the stance foot, held at ``anchor`` (world ankle position) [m]."""
        self.stance = stance
        self.anchor = np.array(anchor, dtype=float)

    def _step(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, tau_ankle: np.ndarray,
              dt: float) -> dict[str, np.ndarray]:
        """One call of the stance's step Function; returns its (reused) outputs."""
        io = self._io
        io["q"][:] = q
        io["v"][:] = v
        io["tau"][:] = tau
        io["tau_ankle"][:] = tau_ankle
        io["anchor"][:] = self.anchor
        io["dt"][0] = dt
        io["alpha"][0] = self.alpha
        io["beta"][0] = self.beta
        self._bufs[self.stance][1]()  # type: ignore[operator]
        return io

    def step_all(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, tau_ankle: np.ndarray,
                 step: float) -> dict[str, np.ndarray]:
        """With ``steps``: one RK4 step's ``q1, v1, vdot, force, swing_pos, swing_vel`` (copies).

        Raises:
            SimulationError: Without ``steps``.
        """
        if self.steps is None:
            raise SimulationError("StanceDynamics.step_all needs step Functions (steps=...)")
        io = self._step(q, v, tau, tau_ankle, step)
        return {k: io[k].copy() for k in _STEP_OUTPUTS}

    def step_with_guard(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray,
                        tau_ankle: np.ndarray, step: float
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`rk4` and the swing ankle's position [m] and velocity [m/s] after it."""
        if self.steps is None:
            q1, v1, _ = self.rk4(q, v, tau, tau_ankle, step)
            pos, vel = self.ankle(self.stance.other, q1, v1)
            return q1, v1, pos, vel
        io = self._step(q, v, tau, tau_ankle, step)
        return (io["q1"].copy(), io["v1"].copy(), io["swing_pos"].copy(),
                io["swing_vel"].copy())

    def __call__(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, tau_ankle: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
        """(v̇ [12], ground force on the stance ankle [N] (3)) at (q, v) under (τ, τ_ankle)."""
        if self.steps is not None:
            io = self._step(q, v, tau, tau_ankle, 0.0)
            return io["vdot"].copy(), io["force"].copy()
        return self._numeric.stance_dynamics(self.stance, q, v, tau, tau_ankle, self.anchor,
                                             self.alpha, self.beta)

    def rk4(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, tau_ankle: np.ndarray,
            step: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One classical Runge-Kutta step of (q̇, v̇) = (v, f(q, v, u)) with u held constant.

        Returns:
            q, v after ``step`` [s], and the contact force at the start of the step [N].
        """
        if self.steps is not None:
            io = self._step(q, v, tau, tau_ankle, step)
            return io["q1"].copy(), io["v1"].copy(), io["force"].copy()
        a1, force = self(q, v, tau, tau_ankle)
        half = 0.5 * step
        q2, v2 = q + half * v, v + half * a1
        a2, _ = self(q2, v2, tau, tau_ankle)
        q3, v3 = q + half * v2, v + half * a2
        a3, _ = self(q3, v3, tau, tau_ankle)
        q4, v4 = q + step * v3, v + step * a3
        a4, _ = self(q4, v4, tau, tau_ankle)
        sixth = step / 6.0
        return (q + sixth * (v + 2.0 * v2 + 2.0 * v3 + v4),
                v + sixth * (a1 + 2.0 * a2 + 2.0 * a3 + a4), force)

    def energy(self, q: np.ndarray, v: np.ndarray) -> float:
        """Total mechanical energy ½ vᵀM v + potential [J]."""
        return self._numeric.energy(q, v)

    def ankle(self, side: Stance, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World position [m] and linear velocity [m/s] of one ankle."""
        return self._numeric.ankle(side, q, v)
