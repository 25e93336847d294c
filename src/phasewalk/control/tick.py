r"""The control tick on the condensed torque QP (:mod:`phasewalk.control.condensed`).

Two solvers of the same condensed QP, both with :class:`~phasewalk.control.qp.TorqueQP`'s
interface (``solve``, ``set_support``, ``row_groups``):

- :class:`CondensedQP` — the condensed data Function (symbolic, or its generated twin) and a
  warm-started ProxSuite QP of 9 variables and no equalities, from Python;
- :class:`OneCallTick` — the whole tick (QP data and its solve by the Goldfarb–Idnani dual
  active set of ``phasewalk/c/pw_qp.c``) as one generated C Function ``pw_tick_<stance>``
  (:mod:`phasewalk.tickgen` writes and compiles it; ``c/pw_tick.h`` documents it), called
  through a preallocated CasADi buffer: one Python-to-native crossing per tick.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from proxsuite import proxqp

from phasewalk.control.condensed import N_FREE, build_condensed_data
from phasewalk.control.contact_limits import ContactGroup, ContactLimits, contact_rows
from phasewalk.control.linearization import N_VARS, gain_vector
from phasewalk.control.qp import QPSolution, group_index
from phasewalk.exceptions import ControlError
from phasewalk.model.biped import Biped
from phasewalk.problem import ContactModel, Control, Stance

__all__ = ["TICK_OUTPUTS", "TICK_STATUS", "CondensedQP", "OneCallTick", "commanded_contact",
           "is_condensed_data", "is_tick"]

ACTIVE_DUAL = 1e-9
"""|multiplier| above which an inequality row counts as active [-]."""

TICK_OUTPUTS = ("x", "y", "dy", "residual", "lam", "status", "iterations", "p", "dp", "ddp")
"""Outputs of a one-call tick Function ``pw_tick_<stance>``."""

TICK_STATUS = {0: "PW_QP_SOLVED", 1: "PW_QP_NOT_CONVEX", 2: "PW_QP_INFEASIBLE",
               3: "PW_QP_MAX_ITER", 4: "PW_QP_BAD_SIZE", 5: "PW_TICK_DATA_FAILED",
               6: "PW_TICK_BAD_STANCE", 7: "PW_TICK_BAD_INPUT"}
"""Return codes of ``pw_qp_solve`` and ``pw_tick`` (``c/pw_qp.h``, ``c/pw_tick.h``)."""


def commanded_contact(biped: Biped, control: Control) -> ContactLimits | None:
    """The sole the controller enforces (margins applied), or None under ``assumed``."""
    if control.contact_model is not ContactModel.ENFORCED:
        return None
    return (ContactLimits.from_foot(biped.foot, control.friction)
            .commanded(control.cop_margin, control.yaw_margin))


def row_groups(contact: ContactLimits | None) -> list[ContactGroup]:
    """The group of each inequality row: six torque rows, then the contact rows."""
    groups = [ContactGroup.TORQUE] * 6
    if contact is not None:
        groups += contact_rows(contact)[2]
    return groups


def is_condensed_data(fn: ca.Function) -> bool:
    """Whether ``fn`` has the signature of :func:`build_condensed_data`."""
    return "support" in fn.name_in() and "N" in fn.name_out()


def is_tick(fn: ca.Function) -> bool:
    """Whether ``fn`` has the signature of a one-call tick (``pw_tick_<stance>``)."""
    return tuple(fn.name_out()) == TICK_OUTPUTS


class _Inputs:
    """The preallocated inputs (q, v, p, ṗ, p̈, K_P, K_D, λ, support) of a tick Function."""

    __slots__ = ("arrays",)

    def __init__(self, control: Control, n_theta: int = 0) -> None:
        self.arrays = {"q": np.zeros(12), "v": np.zeros(12), "p": np.zeros(9),
                       "dp": np.zeros(9), "ddp": np.zeros(9), "kp": gain_vector(control.kp),
                       "kd": gain_vector(control.kd),
                       "reg": np.array([control.regularization]), "support": np.ones(1),
                       "t": np.zeros(1), "theta": np.zeros(n_theta), "window": np.zeros(2),
                       "from_reference": np.zeros(1)}

    def bind(self, buf: object, fn: ca.Function) -> None:
        for i, name in enumerate(fn.name_in()):
            buf.set_arg(i, memoryview(self.arrays[name]))  # type: ignore[attr-defined]

    def fill(self, q: np.ndarray, v: np.ndarray, p: np.ndarray, dp: np.ndarray,
             ddp: np.ndarray) -> None:
        a = self.arrays
        a["q"][:] = q
        a["v"][:] = v
        a["p"][:] = p
        a["dp"][:] = dp
        a["ddp"][:] = ddp


class _Base:
    """What both tick solvers share: the contact rows, their groups and the support scale."""

    __slots__ = ("_contact", "_group_of_row", "_groups", "_inputs", "control", "stance")

    def __init__(self, biped: Biped, control: Control, stance: Stance) -> None:
        self.control = control
        self.stance = stance
        self._contact = commanded_contact(biped, control)
        self._groups = row_groups(self._contact)
        self._group_of_row = np.array([group_index(g) for g in self._groups], dtype=int)
        self._inputs = _Inputs(control)

    @property
    def row_groups(self) -> list[ContactGroup]:
        """The group of each inequality row."""
        return list(self._groups)

    def set_support(self, scale: float) -> None:
        """Scale the enforced sole polygon by ``scale`` ∈ (0, 1] about the ankle (the load
        transfer of :class:`~phasewalk.control.qp.Controller`); no effect under ``assumed``."""
        self._inputs.arrays["support"][0] = float(scale)

    def _active(self, lam: np.ndarray) -> np.ndarray:
        active = np.zeros(len(ContactGroup), dtype=bool)
        active[self._group_of_row[np.abs(lam) > ACTIVE_DUAL]] = True
        return active


class CondensedQP(_Base):
    """The condensed QP's data Function and a warm-started ProxSuite QP (9 variables).

    Args:
        biped: The robot.
        control: Gains, contact model, friction, margins and regularization λ.
        stance: The stance foot.
        torque_limit: Override of the hip/knee torque bounds [N·m] (6); None for the model's.
        eps: ProxSuite absolute tolerance ``eps_abs``.
        max_iter: ProxSuite iteration limit.
        data: A replacement of :func:`build_condensed_data`'s Function (its generated twin);
            None builds the symbolic one.
    """

    __slots__ = ("_buf", "_eval", "_initialized", "_out", "data", "qp")

    def __init__(self, biped: Biped, control: Control, stance: Stance,
                 torque_limit: np.ndarray | None = None, eps: float = 1e-10,
                 max_iter: int = 1000, data: ca.Function | None = None) -> None:
        super().__init__(biped, control, stance)
        limit = biped.torque_limit if torque_limit is None else np.asarray(torque_limit, float)
        self.data = (build_condensed_data(biped, stance, limit, self._contact)
                     if data is None else data)
        n_in = len(self._groups)
        self._out = {"H": np.zeros((N_FREE, N_FREE)), "g": np.zeros(N_FREE),
                     "Ct": np.zeros((N_FREE, n_in)), "l": np.zeros(n_in), "u": np.zeros(n_in),
                     "x0": np.zeros(N_VARS), "Nt": np.zeros((N_FREE, N_VARS)),
                     "y": np.zeros(9), "dy": np.zeros(9), "target": np.zeros(9)}
        self._buf, self._eval = self.data.buffer()
        self._inputs.bind(self._buf, self.data)
        for i, name in enumerate(("H", "g", "Ct", "l", "u", "x0", "Nt", "y", "dy", "target")):
            self._buf.set_res(i, memoryview(self._out[name]))
        self.qp = proxqp.dense.QP(N_FREE, 0, n_in)
        s = self.qp.settings
        s.eps_abs, s.eps_rel, s.max_iter = eps, 0.0, max_iter
        # As in TorqueQP: the default infeasibility test fires falsely on the wrench-cone rows.
        s.eps_primal_inf = s.eps_dual_inf = 1e-9
        s.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        self._initialized = False

    def _cold(self, out: dict[str, np.ndarray], c_mat: np.ndarray) -> None:
        """Re-initialize the ProxSuite QP and solve it without an initial guess."""
        settings = self.qp.settings
        settings.initial_guess = proxqp.InitialGuess.NO_INITIAL_GUESS
        self.qp.init(out["H"], out["g"], None, None, c_mat, out["l"], out["u"])
        self.qp.solve()
        settings.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT

    def solve(self, q: np.ndarray, v: np.ndarray, p: np.ndarray, dp: np.ndarray,
              ddp: np.ndarray) -> QPSolution:
        """Solve the condensed QP at a state for the nominal outputs p, ṗ, p̈ (warm-started
        from the previous solution; retried from a cold start if that fails).

        Returns:
            A :class:`~phasewalk.control.qp.QPSolution` of the full 24 variables.

        Raises:
            ControlError: With ProxSuite's status when the QP is not solved.
        """
        self._inputs.fill(q, v, p, dp, ddp)
        self._eval()
        out = self._out
        c_mat = out["Ct"].T
        warm = self._initialized
        if warm:
            self.qp.update(H=out["H"], g=out["g"], C=c_mat, l=out["l"], u=out["u"])
        else:
            self.qp.init(out["H"], out["g"], None, None, c_mat, out["l"], out["u"])
            self._initialized = True
        self.qp.solve()
        info = self.qp.results.info
        if warm and info.status != proxqp.QPSolverOutput.PROXQP_SOLVED:
            # A warm start from the previous tick's primal-dual point can stall when the active
            # set changes (measured: 1996 iterations at a dual residual of 1.9e-9 against
            # eps_abs 1e-10 in the 0.20 m/s lateral push walk, where a cold start solves in 11;
            # 1000 iterations at 2.71 s of push_recovery with COM_SURFACE over 3 steps, where
            # a cold start takes 8): retry cold once.
            self._cold(out, c_mat)
            info = self.qp.results.info
        if info.status != proxqp.QPSolverOutput.PROXQP_SOLVED:
            self._initialized = False
            raise ControlError("proxqp", info.status.name,
                               f"{self.stance.value} stance (condensed QP), {info.iter} "
                               f"iterations, primal residual {info.pri_res:.3g}, dual "
                               f"residual {info.dua_res:.3g}")
        a = np.asarray(self.qp.results.x)
        x = out["x0"] + a @ out["Nt"]
        residual = float(np.linalg.norm(a - out["target"]))
        return QPSolution(x, out["y"].copy(), out["dy"].copy(), residual,
                          self._active(np.asarray(self.qp.results.z)), int(info.iter))


class OneCallTick(_Base):
    """The whole tick as one generated Function ``pw_tick_<stance>`` (see module docstring).

    Args:
        biped: The robot.
        control: Gains, contact model, friction, margins and regularization λ (the contact
            model and margins must be those the Function was generated for).
        stance: The stance foot.
        tick: The tick Function (``casadi.external`` of :mod:`phasewalk.tickgen`'s library).

    Raises:
        ControlError: If the Function's inequality rows do not match ``control``'s model.
    """

    __slots__ = ("_buf", "_eval", "_out", "tick")

    def __init__(self, biped: Biped, control: Control, stance: Stance,
                 tick: ca.Function) -> None:
        super().__init__(biped, control, stance)
        n_in = len(self._groups)
        if tick.size1_out("lam") != n_in:
            raise ControlError("tick", "MISMATCH",
                               f"{tick.name()} has {tick.size1_out('lam')} inequality rows, "
                               f"contact model {control.contact_model.value!r} has {n_in}")
        self.tick = tick
        self._inputs = _Inputs(control, tick.size1_in("theta"))
        self._out = {"x": np.zeros(N_VARS), "y": np.zeros(9), "dy": np.zeros(9),
                     "residual": np.zeros(1), "lam": np.zeros(n_in), "status": np.zeros(1),
                     "iterations": np.zeros(1), "p": np.zeros(9), "dp": np.zeros(9),
                     "ddp": np.zeros(9)}
        self._buf, self._eval = tick.buffer()
        self._inputs.bind(self._buf, tick)
        for i, name in enumerate(TICK_OUTPUTS):
            self._buf.set_res(i, memoryview(self._out[name]))

    def solve(self, q: np.ndarray, v: np.ndarray, p: np.ndarray, dp: np.ndarray,
              ddp: np.ndarray) -> QPSolution:
        """One tick at a state for the nominal outputs p, ṗ, p̈ (one native call).

        Returns:
            A :class:`~phasewalk.control.qp.QPSolution`.

        Raises:
            ControlError: With the solver's status (``TICK_STATUS``) when it fails.
        """
        self._inputs.fill(q, v, p, dp, ddp)
        self._inputs.arrays["from_reference"][0] = 0.0
        return self._run()

    def solve_at(self, q: np.ndarray, v: np.ndarray, t: float, theta: np.ndarray,
                 t_start: float, t_end: float
                 ) -> tuple[QPSolution, np.ndarray, np.ndarray, np.ndarray]:
        """One tick with its references evaluated in the same call: step θ's outputs at t in
        the window [t_start, t_end) (extended linearly outside it, as
        :class:`~phasewalk.sim.reference.StepReference` does).

        Returns:
            The solution and the references (p, ṗ, p̈) used.

        Raises:
            ControlError: With the solver's status when it fails.
        """
        a = self._inputs.arrays
        a["q"][:] = q
        a["v"][:] = v
        a["t"][0] = t
        a["theta"][:] = theta
        a["window"][0], a["window"][1] = t_start, t_end
        a["from_reference"][0] = 1.0
        sol = self._run()
        out = self._out
        return sol, out["p"].copy(), out["dp"].copy(), out["ddp"].copy()

    def _run(self) -> QPSolution:
        self._eval()
        out = self._out
        status = int(out["status"][0])
        if status != 0:
            raise ControlError("pw_tick", TICK_STATUS.get(status, f"code {status}"),
                               f"{self.stance.value} stance, "
                               f"{int(out['iterations'][0])} iterations")
        return QPSolution(out["x"].copy(), out["y"].copy(), out["dy"].copy(),
                          float(out["residual"][0]), self._active(out["lam"]),
                          int(out["iterations"][0]))

