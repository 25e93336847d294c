r"""The tracking law of Section 5.2 as a torque QP, and the :class:`Controller`.

:class:`TorqueQP` is the QP in its full 24 variables, solved by ProxSuite; the controller by
default solves the same QP condensed onto its 9 free directions
(:mod:`phasewalk.control.condensed`, :mod:`phasewalk.control.tick`), the same solution.

Decision variables x = (v̇ [12], τ [6], τ_ankle [3], f [3]) (see
:mod:`phasewalk.control.linearization`). The QP is

    min_x  ½‖J_r v̇ + J̇_r v − r̈_des‖² + ½ λ (‖τ‖² + ‖τ_ankle‖²)
    s.t.   M v̇ − Sᵀτ − J_ωᵀτ_ankle − J_pᵀ f = −h,     J_p v̇ = −J̇_p v,
           −τ_max ≤ τ ≤ τ_max,
           contact rows of :mod:`phasewalk.control.contact_limits` (``enforced`` model only),

with r̈_des = p̈ − K_P y − K_D ẏ. Since the 15 equalities leave exactly 9 directions and J_r
spans them (D invertible), with no inequality active and λ = 0 its solution is the closed
form law; with limits active it is the least-squares tracking compromise.

ProxSuite's dense form is ``min ½ xᵀHx + gᵀx, A x = b, l ≤ C x ≤ u``; (H, g, A, b, C, l, u)
and the output errors (y, ẏ) come from one ``casadi.Function`` ``qp_data_<stance>`` of
(q, v, p, dp, ddp, kp, kd, reg), built once per stance and evaluated through a preallocated
CasADi buffer (no per-tick allocation); the ProxSuite object is built once and warm-started
from its previous solution.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np
from proxsuite import proxqp

from phasewalk.control.contact_limits import (
    ContactGroup,
    ContactLimits,
    contact_rows,
    contact_upper,
)
from phasewalk.control.linearization import FORCE, N_VARS, TAU, TAU_ANKLE, VDOT, gain_vector
from phasewalk.control.tracking import tracking_terms
from phasewalk.exceptions import ControlError
from phasewalk.model.biped import Biped
from phasewalk.model.layout import ACTUATED
from phasewalk.problem import ContactModel, Control, Stance

if TYPE_CHECKING:
    from phasewalk.control.tick import CondensedQP, OneCallTick

__all__ = ["Controller", "QPSolution", "TorqueQP", "build_qp_data", "group_index"]

N_EQ = 15
LOAD_TRANSFER_START = 0.25
"""Fraction of the sole polygon the new stance may use at its first contact [-]."""
ACTIVE_DUAL = 1e-9
"""|z_i| above which an inequality row counts as active [-]."""


def build_qp_data(biped: Biped, stance: Stance, torque_limit: np.ndarray,
                  contact: ContactLimits | None) -> ca.Function:
    """``qp_data_<stance>(q, v, p, dp, ddp, kp, kd, reg) -> (H, g, A, b, C, l, u, y, dy, target,
    J_r)``, every output dense (the evaluation buffer writes each in full, column-major).

    ``target`` = r̈_des − J̇_r v, the output acceleration J_r v̇ must meet [m/s², rad/s²].

    Args:
        biped: The robot.
        stance: The stance foot.
        torque_limit: τ_max of the six hip/knee joints [N·m] (6).
        contact: Foot limits to enforce as rows, or None (``assumed`` model: torque rows only).
    """
    t = tracking_terms(biped, stance)
    m, h, jp, jdp, jw, jr = t.m, t.h, t.jp, t.jdp, t.jw, t.jr

    e_mat = ca.SX.zeros(9, N_VARS)
    e_mat[:, VDOT] = jr
    weight = ca.SX.zeros(N_VARS)
    weight[TAU] = 1.0
    weight[TAU_ANKLE] = 1.0
    hess = e_mat.T @ e_mat + ca.diag(t.reg * weight)
    grad = -e_mat.T @ t.target

    a_mat = ca.SX.zeros(N_EQ, N_VARS)
    a_mat[:12, VDOT] = m
    sel = np.zeros((12, 6))
    sel[ACTUATED, :] = np.eye(6)
    a_mat[:12, TAU] = -sel
    a_mat[:12, TAU_ANKLE] = -jw.T
    a_mat[:12, FORCE] = -jp.T
    a_mat[12:, VDOT] = jp
    b_vec = ca.vertcat(-h, -jdp)

    c_mat, lower, upper = _inequalities(torque_limit, contact)
    return ca.Function(
        f"qp_data_{stance.value}", [t.q, t.v, t.p, t.dp, t.ddp, t.kp, t.kd, t.reg],
        [ca.densify(x) for x in (hess, grad, a_mat, b_vec, ca.DM(c_mat), ca.DM(lower),
                                 ca.DM(upper), t.y, t.dy, t.target, jr)],
        ["q", "v", "p", "dp", "ddp", "kp", "kd", "reg"],
        ["H", "g", "A", "b", "C", "l", "u", "y", "dy", "target", "J_r"], {"cse": True})


def _inequalities(torque_limit: np.ndarray, contact: ContactLimits | None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rows = np.zeros((6, N_VARS))
    rows[:, TAU] = np.eye(6)
    lower, upper = -np.asarray(torque_limit, float), np.asarray(torque_limit, float)
    if contact is None:
        return rows, lower, upper
    c_c, l_c, groups = contact_rows(contact)
    extra = np.zeros((len(groups), N_VARS))
    extra[:, 18:24] = c_c
    return (np.vstack([rows, extra]), np.concatenate([lower, l_c]),
            np.concatenate([upper, contact_upper(groups)]))


def _row_groups(contact: ContactLimits | None) -> list[ContactGroup]:
    groups = [ContactGroup.TORQUE] * 6
    if contact is not None:
        groups += contact_rows(contact)[2]
    return groups


@dataclass(frozen=True, slots=True)
class QPSolution:
    """One tick's QP solution.

    Attributes:
        x: The 24 decision variables (v̇, τ, τ_ankle, f).
        y: Output errors r(q) − p(t) (9).
        dy: Their rates J_r v − ṗ (9).
        residual: ‖J_r v̇ + J̇_r v − r̈_des‖ at the solution [m/s², rad/s²].
        active: Per :class:`ContactGroup`, whether one of its rows is active (6, bool).
        iterations: ProxSuite iterations.
    """

    x: np.ndarray
    y: np.ndarray
    dy: np.ndarray
    residual: float
    active: np.ndarray
    iterations: int

    @property
    def tau(self) -> np.ndarray:
        """Hip and knee torques [N·m] (6)."""
        return self.x[TAU]

    @property
    def tau_ankle(self) -> np.ndarray:
        """Stance-ankle torques, ground on shank, world frame [N·m] (3)."""
        return self.x[TAU_ANKLE]

    @property
    def force(self) -> np.ndarray:
        """Ground force on the stance ankle, world frame [N] (3)."""
        return self.x[FORCE]

    @property
    def vdot(self) -> np.ndarray:
        """Predicted accelerations [m/s², rad/s²] (12)."""
        return self.x[VDOT]


class TorqueQP:
    """The torque QP of one stance foot: a CasADi data Function and a warm-started ProxSuite QP.

    Args:
        biped: The robot.
        control: Gains, contact model, friction and regularization λ.
        stance: The stance foot.
        torque_limit: Override of the hip/knee torque bounds [N·m] (6); None for the model's.
        eps: ProxSuite absolute tolerance ``eps_abs``.
        max_iter: ProxSuite iteration limit.
        data: A replacement of :func:`build_qp_data`'s Function with the same signature
            (e.g. its generated twin, ``casadi.external``); None builds the symbolic one.
    """

    __slots__ = ("_buf", "_c_mat", "_c_stale", "_contact", "_eval", "_group_of_row", "_groups",
                 "_in", "_initialized", "_n_in", "_out", "_support", "qp", "control", "data",
                 "stance")

    def __init__(self, biped: Biped, control: Control, stance: Stance,
                 torque_limit: np.ndarray | None = None, eps: float = 1e-10,
                 max_iter: int = 1000, data: ca.Function | None = None) -> None:
        self.control = control
        self.stance = stance
        contact = (ContactLimits.from_foot(biped.foot, control.friction)
                   .commanded(control.cop_margin, control.yaw_margin)
                   if control.contact_model is ContactModel.ENFORCED else None)
        limit = biped.torque_limit if torque_limit is None else np.asarray(torque_limit, float)
        self.data = build_qp_data(biped, stance, limit, contact) if data is None else data
        self._contact = contact
        self._support = 1.0
        self._c_stale = False
        self._groups = _row_groups(contact)
        self._group_of_row = np.array([group_index(g) for g in self._groups], dtype=int)
        self._n_in = len(self._groups)
        self._in = {"q": np.zeros(12), "v": np.zeros(12), "p": np.zeros(9), "dp": np.zeros(9),
                    "ddp": np.zeros(9), "kp": gain_vector(control.kp),
                    "kd": gain_vector(control.kd), "reg": np.array([control.regularization])}
        c_mat, lower, upper = (np.array(x) for x in self.data(*[np.zeros(n) for n in
                                                               (12, 12, 9, 9, 9, 9, 9, 1)])[4:7])
        self._out = {"H": np.zeros((N_VARS, N_VARS)), "g": np.zeros(N_VARS),
                     "At": np.zeros((N_VARS, N_EQ)), "b": np.zeros(N_EQ),
                     "C": c_mat, "l": lower.ravel(), "u": upper.ravel(),
                     "y": np.zeros(9), "dy": np.zeros(9), "target": np.zeros(9), "Jt": np.zeros((12, 9))}
        self._c_mat = np.array(c_mat, dtype=float)
        self._buf, self._eval = self.data.buffer()
        for i, name in enumerate(self.data.name_in()):
            self._buf.set_arg(i, memoryview(self._in[name]))
        for i, name in enumerate(("H", "g", "At", "b")):
            self._buf.set_res(i, memoryview(self._out[name]))
        self._buf.set_res(7, memoryview(self._out["y"]))
        self._buf.set_res(8, memoryview(self._out["dy"]))
        self._buf.set_res(9, memoryview(self._out["target"]))
        self._buf.set_res(10, memoryview(self._out["Jt"]))
        self.qp = proxqp.dense.QP(N_VARS, N_EQ, self._n_in)
        self.qp.settings.eps_abs = eps
        self.qp.settings.eps_rel = 0.0
        self.qp.settings.max_iter = max_iter
        # ProxSuite's default infeasibility test (1e-4) fires falsely on the wrench-cone rows of
        # feasible QPs (checked with a HiGHS feasibility LP in tests/test_control_qp.py).
        self.qp.settings.eps_primal_inf = 1e-9
        self.qp.settings.eps_dual_inf = 1e-9
        self.qp.settings.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        self._initialized = False

    def set_support(self, scale: float) -> None:
        """Scale the enforced sole polygon (CoP rows and the wrench cone's yaw rows) by
        ``scale`` ∈ (0, 1] about the ankle: the load transfer of :class:`Controller`.

        No effect under the ``assumed`` model (no contact rows).
        """
        if self._contact is None or scale == self._support:
            return
        self._support = float(scale)
        shrunk = dataclasses.replace(self._contact,
                                     half_length=self._contact.half_length * scale,
                                     half_width=self._contact.half_width * scale)
        self._c_mat[6:, 18:24] = contact_rows(shrunk)[0]
        self._c_stale = True

    @property
    def row_groups(self) -> list[ContactGroup]:
        """The group of each inequality row."""
        return list(self._groups)

    def evaluate(self, q: np.ndarray, v: np.ndarray, p: np.ndarray, dp: np.ndarray,
                 ddp: np.ndarray) -> dict[str, np.ndarray]:
        """Fill the QP data for a state and reference; returns the (reused) arrays.

        The returned dict holds ``H, g, At (= Aᵀ), b, C, l, u, y, dy, target, Jt (= J_rᵀ)``; it is overwritten by the
        next call.
        """
        self._in["q"][:] = q
        self._in["v"][:] = v
        self._in["p"][:] = p
        self._in["dp"][:] = dp
        self._in["ddp"][:] = ddp
        self._eval()
        return self._out

    def solve(self, q: np.ndarray, v: np.ndarray, p: np.ndarray, dp: np.ndarray,
              ddp: np.ndarray) -> QPSolution:
        """Solve the QP at a state for the nominal outputs p, ṗ, p̈.

        Raises:
            ControlError: With ProxSuite's status when the QP is not solved.
        """
        out = self.evaluate(q, v, p, dp, ddp)
        a_mat = out["At"].T
        if self._initialized and self._c_stale:
            self.qp.update(H=out["H"], g=out["g"], A=a_mat, b=out["b"], C=self._c_mat)
        elif self._initialized:
            self.qp.update(H=out["H"], g=out["g"], A=a_mat, b=out["b"])
        else:
            self.qp.init(out["H"], out["g"], a_mat, out["b"], self._c_mat, out["l"], out["u"])
            self._initialized = True
        self._c_stale = False
        self.qp.solve()
        info = self.qp.results.info
        if info.status != proxqp.QPSolverOutput.PROXQP_SOLVED:
            self._initialized = False
            raise ControlError("proxqp", info.status.name,
                               f"{self.stance.value} stance, {info.iter} iterations, primal "
                               f"residual {info.pri_res:.3g}, dual residual {info.dua_res:.3g}")
        x = np.array(self.qp.results.x)
        z = self.qp.results.z
        active = np.zeros(len(ContactGroup), dtype=bool)
        active[self._group_of_row[np.abs(np.asarray(z)) > ACTIVE_DUAL]] = True
        residual = float(np.linalg.norm(out["Jt"].T @ x[VDOT] - out["target"]))
        return QPSolution(x, out["y"].copy(), out["dy"].copy(), residual, active,
                          int(info.iter))


def group_index(group: ContactGroup) -> int:
    """Position of a group in :class:`ContactGroup` order."""
    return list(ContactGroup).index(group)


class Controller:
    """The tracking controller: one QP per stance foot, built on first use.

    By default each stance solves the condensed QP (:class:`~phasewalk.control.tick.CondensedQP`:
    9 variables, no equalities, same solution as :class:`TorqueQP`) with its symbolic data.
    ``qp_data`` replaces a stance's Function, and its signature picks the solver:

    - a condensed data Function (:func:`~phasewalk.control.condensed.build_condensed_data` or its
      generated twin): :class:`~phasewalk.control.tick.CondensedQP`;
    - a one-call tick ``pw_tick_<stance>`` (:mod:`phasewalk.tickgen`):
      :class:`~phasewalk.control.tick.OneCallTick`;
    - the full QP's data (:func:`build_qp_data` or its twin): :class:`TorqueQP` (24 variables,
      15 equalities, ProxSuite).

    Args:
        biped: The robot.
        control: Gains, contact model, friction and regularization.
        torque_limit: Override of the hip/knee torque bounds [N·m] (6); None for the model's
            (a one-call tick carries the bounds it was generated with).
        qp_data: Replacement Functions per stance (see above); None builds the symbolic
            condensed data.
    """

    __slots__ = ("_qp_data", "_qps", "_sides", "biped", "control", "torque_limit")

    def __init__(self, biped: Biped, control: Control,
                 torque_limit: np.ndarray | None = None,
                 qp_data: Mapping[Stance, ca.Function] | None = None) -> None:
        self.biped = biped
        self.control = control
        self.torque_limit = torque_limit
        self._qp_data = dict(qp_data) if qp_data is not None else {}
        self._qps: dict[Stance, TorqueQP | CondensedQP | OneCallTick] = {}
        self._sides: list[TorqueQP | CondensedQP | OneCallTick | None] = [None, None]

    def qp(self, stance: Stance) -> TorqueQP | CondensedQP | OneCallTick:
        """The QP of one stance foot (``solve``, ``set_support``, ``row_groups``)."""
        qp = self._sides[0 if stance is Stance.LEFT else 1]
        if qp is not None:
            return qp
        if stance not in self._qps:
            from phasewalk.control.tick import CondensedQP, OneCallTick, is_condensed_data, is_tick

            fn = self._qp_data.get(stance)
            if fn is None or is_condensed_data(fn):
                self._qps[stance] = CondensedQP(self.biped, self.control, stance,
                                                self.torque_limit, data=fn)
            elif is_tick(fn):
                self._qps[stance] = OneCallTick(self.biped, self.control, stance, fn)
            else:
                self._qps[stance] = TorqueQP(self.biped, self.control, stance,
                                             self.torque_limit, data=fn)
        self._sides[0 if stance is Stance.LEFT else 1] = self._qps[stance]
        return self._qps[stance]

    def __call__(self, stance: Stance, q: np.ndarray, v: np.ndarray, p: np.ndarray,
                 dp: np.ndarray, ddp: np.ndarray) -> QPSolution:
        """Solve the torque QP of ``stance`` (raises ControlError on failure)."""
        return self.qp(stance).solve(q, v, p, dp, ddp)

    def tick_at(self, stance: Stance, q: np.ndarray, v: np.ndarray, t: float,
                theta: np.ndarray, t_start: float, t_end: float
                ) -> tuple[QPSolution, np.ndarray, np.ndarray, np.ndarray] | None:
        """The tick with its references in the same native call (a one-call tick only): step
        θ's outputs at t in [t_start, t_end), see
        :meth:`~phasewalk.control.tick.OneCallTick.solve_at`; None for other solvers.

        Raises:
            ControlError: On failure.
        """
        solve_at = getattr(self.qp(stance), "solve_at", None)
        return None if solve_at is None else solve_at(q, v, t, theta, t_start, t_end)

    def load_transfer(self, stance: Stance, since_touchdown: float) -> None:
        """The load transfer at touchdown (``control.load_transfer_time`` T_lt > 0): for a time
        τ after the landing foot's first contact, the enforced sole polygon of the new stance is
        scaled by LOAD_TRANSFER_START + (1 − LOAD_TRANSFER_START) τ / T_lt, so its centre of
        pressure starts near the ankle and reaches the sole's edges only as the landing foot
        takes the load, instead of the whole wrench jumping onto the edge of a foot that has
        just touched. Called by the simulator every tick with τ (inf before the first
        touchdown)."""
        t_lt = self.control.load_transfer_time
        scale = 1.0 if t_lt <= 0.0 or since_touchdown >= t_lt else \
            LOAD_TRANSFER_START + (1.0 - LOAD_TRANSFER_START) * max(since_touchdown, 0.0) / t_lt
        self.qp(stance).set_support(scale)
