"""The Algorithm 2 solver of one stance: its NLP (:mod:`phasewalk.trajectory.algorithm2_nlp`)
with a solver, solved per step.

:func:`algorithm2` builds the NLP once per robot and stance; :attr:`Algorithm2.problem` is
the ``nlpsol`` problem dict so another plugin (``sqpmethod`` + ``qrqp``, fatrop) can be
swapped in, and :meth:`Algorithm2.with_solver` (or ``algorithm2(..., solver=<Function>)``)
takes any solver Function of the same signature, e.g. a generated twin
(``casadi.external``). Such a solver reports no statistics; its solutions are accepted by a
KKT certificate (:func:`phasewalk.codegen.certify`).
"""

from __future__ import annotations

import dataclasses
import enum
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, TypeAlias, cast

import casadi as ca
import numpy as np

from phasewalk.buffered import BufferedFunction
from phasewalk.exceptions import TrajectoryError
from phasewalk.kkt import certify, nlp_certificate
from phasewalk.model import Biped
from phasewalk.problem import Stance, Trajectory
from phasewalk.trajectory.algorithm2_nlp import (
    CONSTRAINT_NAMES,
    build_problem,
    constraint_bounds,
    pack_parameters,
)
from phasewalk.trajectory.solver_options import default_options

__all__ = ["Algorithm2", "SolverChoice", "StepSolution", "Touchdown", "algorithm2"]

SolverChoice: TypeAlias = "str | ca.Function | Mapping[Stance, ca.Function | Algorithm2]"
"""An ``nlpsol`` plugin name, a solver Function (e.g. a generated twin), or one per stance;
per stance also a prepared :class:`Algorithm2` (what a control loop's supervisor holds, so a
re-plan pairs nothing)."""

_STATIONARITY_TOL = 1e-8  # [∇f units] KKT certificate of a replacement solver's output


@dataclass(frozen=True, slots=True)
class StepSolution:
    """One solve of Algorithm 2.

    Attributes:
        touchdown_velocity: Pre-impact swing velocity ṗ_Sw,k(ζ_k⁻) [m/s].
        heights: Heights of the free swing control points [m].
        residual: ‖ṽ_H,k − ṗ_CoM,k+1(ζ_k)‖ [m/s].
        post_velocity: (ṽ_H, ṽ_Tr, ṽ_Sw) [m/s, rad/s, m/s] (9).
        impulse: Ground impulse Λ on the landing ankle [N·s] (3).
        q: θ⁻ = θ⁺ [m, rad] (12).
        v_minus: θ̇⁻ [m/s, rad/s] (12).
        v_plus: θ̇⁺ (12).
        status: Solver return status.
        iterations: Solver iterations.
    """

    touchdown_velocity: np.ndarray
    heights: np.ndarray
    residual: float
    post_velocity: np.ndarray
    impulse: np.ndarray
    q: np.ndarray
    v_minus: np.ndarray
    v_plus: np.ndarray
    status: str
    iterations: int


class Touchdown(enum.Enum):
    """How the touchdown velocity is chosen."""

    OPTIMAL = "optimal"
    """Algorithm 2: minimize the post-impact hip-velocity mismatch."""
    NAIVE = "naive"
    """Baseline: zero horizontal velocity, the minimum downward speed."""


@dataclass(frozen=True, slots=True, eq=False)
class Algorithm2:
    """The Algorithm 2 NLP of one stance, built once, solved per step.

    Attributes:
        stance: Stance foot of the steps it solves (the landing foot is ``stance.other``).
        problem: The ``nlpsol`` problem dict {x, p, f, g} (SX: the impact's KKT system is
            solved symbolically, so the NLP is one flat expression graph).
        evaluate: Function ``algorithm2_eval_<stance>``: inputs ``x`` (6), ``p``; outputs
            ``residual`` [m/s], ``post_velocity`` (9), ``impulse`` (3), ``q`` (12),
            ``v_minus`` (12), ``v_plus`` (12).
        solver: The ``nlpsol`` Function (IPOPT unless another plugin was given), or a
            replacement of the same signature (:meth:`with_solver`).
        solver_name: Its plugin name (the Function's name for a replacement).
        certificate: KKT residuals (:func:`phasewalk.codegen.nlp_certificate`) that accept a
            replacement solver's output, which carries no statistics; None for ``nlpsol``.
    """

    stance: Stance
    problem: dict[str, ca.SX] = field(repr=False)
    evaluate: ca.Function = field(repr=False)
    solver: ca.Function = field(repr=False)
    solver_name: str
    certificate: ca.Function | None = field(default=None, repr=False)
    calls: _Buffered | None = field(default=None, repr=False, compare=False)
    """The evaluation and the certificate through preallocated buffers (built here if None;
    shared by the copies :meth:`with_solver` makes)."""

    def __post_init__(self) -> None:
        # The evaluation and the certificate of every solve through preallocated buffers
        # (phasewalk.buffered): ~0.15 ms less per re-planned step. The solver is called as
        # usual: an nlpsol's statistics, a generated twin's one work memory.
        if self.calls is None:
            object.__setattr__(self, "calls", _Buffered(BufferedFunction(self.evaluate),
                                                        _buffered(self.certificate)))

    def with_solver(self, solver: ca.Function, certificate: ca.Function | None = None,
                    buffered: BufferedFunction | None = None) -> Algorithm2:
        """The same NLP solved by another Function with ``nlpsol``'s signature (e.g. the
        generated twin of an ``sqpmethod`` solver loaded with ``casadi.external``);
        ``certificate``: this NLP's KKT certificate if already built (else built here), and
        ``buffered`` its buffered call if already built.

        Raises:
            TrajectoryError: If its inputs or outputs do not match this NLP's.
        """
        want = {"x0": self.problem["x"].shape, "p": self.problem["p"].shape,
                "lbg": self.problem["g"].shape, "x": self.problem["x"].shape,
                "lam_g": self.problem["g"].shape}
        have = {n: solver.size_in(n) for n in ("x0", "p", "lbg") if n in solver.name_in()}
        have |= {n: solver.size_out(n) for n in ("x", "lam_g") if n in solver.name_out()}
        if have != want:
            raise TrajectoryError(solver.name(), "incompatible",
                                  f"{self.stance.value} stance: solver sizes {have} do not "
                                  f"match the Algorithm 2 NLP's {want}")
        if certificate is None:
            certificate = nlp_certificate(self.problem, f"algorithm2_kkt_{self.stance.value}")
        assert self.calls is not None
        calls = _Buffered(self.calls.evaluate, buffered if buffered is not None and
                          buffered.function is certificate else _buffered(certificate))
        return dataclasses.replace(self, solver=solver, solver_name=solver.name(),
                                   certificate=certificate, calls=calls)

    @staticmethod
    def parameters(**values: Any) -> np.ndarray:
        """Pack named parameters (see :data:`~phasewalk.trajectory.algorithm2_nlp.PARAMETERS`)
        into the vector p (:func:`~phasewalk.trajectory.algorithm2_nlp.pack_parameters`)."""
        return pack_parameters(**values)

    @staticmethod
    def bounds(settings: Trajectory) -> dict[str, np.ndarray]:
        """lbx, ubx, lbg, ubg for the settings
        (:func:`~phasewalk.trajectory.algorithm2_nlp.constraint_bounds`)."""
        return constraint_bounds(settings)

    def solve(self, p: np.ndarray, settings: Trajectory, x0: np.ndarray, *,
              touchdown: Touchdown = Touchdown.OPTIMAL, step: int = 0,
              lam_x0: np.ndarray | None = None, lam_g0: np.ndarray | None = None
              ) -> tuple[StepSolution, dict[str, np.ndarray]]:
        """Solve for one step, warm-started from x0 (and multipliers when given).

        ``settings`` gives the bounds (speeds, trunk rates); the landing slope σ is an entry of
        the parameter vector ``p`` (``touchdown_slope``), fixed when ``p`` was packed.

        Returns:
            The solution and the raw solver output (x, lam_x, lam_g) for the next warm start.

        Raises:
            TrajectoryError: If the solver does not succeed (status attached, step named).
        """
        b = self.bounds(settings)
        if touchdown is Touchdown.NAIVE:
            fixed = np.array([0.0, 0.0, -settings.min_touchdown_speed])
            b["lbx"][:3] = b["ubx"][:3] = fixed
            x0 = np.r_[fixed, x0[3:]]
        args: dict[str, Any] = {"x0": x0, "p": p, **b}
        if lam_x0 is not None:
            args["lam_x0"] = lam_x0
        if lam_g0 is not None:
            args["lam_g0"] = lam_g0
        out, success, status = self._run(args, step)
        if not success:
            # An SQP can stall ("search direction too small") on a hard swing (a foot that must
            # clear a riser just ahead of its toe): restarting from where it stopped, without
            # its multipliers, measured to reach IPOPT's optimum (to 7e-11 m/s).
            restart = {k: v for k, v in args.items() if k not in ("x0", "lam_x0", "lam_g0")}
            out, success, status = self._run({**restart, "x0": np.array(out["x"]).ravel()},
                                             step)
        if not success:
            raise TrajectoryError(self.solver_name, status, _diagnose(step, out, b))
        x = np.array(out["x"]).ravel()
        sol = self._solution(x, p, status, int(self.solver.stats().get("iter_count", -1)))
        raw = {k: np.array(out[k]).ravel() for k in ("x", "lam_x", "lam_g")}
        return sol, raw

    def _run(self, args: dict[str, Any], step: int) -> tuple[dict[str, Any], bool, str]:
        """One call of the solver: its output, whether it succeeded and its status."""
        try:
            out = self.solver(**args)
        except RuntimeError as e:  # e.g. a generated twin whose evaluation fails
            raise TrajectoryError(self.solver_name, "exception",
                                  f"step {step}: {' '.join(str(e).split())[:200]}") from None
        stats = self.solver.stats()
        if self.certificate is not None and "success" not in stats:
            # Stationarity to 1e-8: the generated sqpmethod runs at tol_du 1e-10, and a point
            # it stalled at (its own status would say so) must not pass for an optimum.
            assert self.calls is not None
            success, status = certify(self.calls.certificate or self.certificate, out, args,
                                      dual_tol=_STATIONARITY_TOL, complementarity_tol=1e-6)
        else:
            success, status = bool(stats.get("success", False)), \
                str(stats.get("return_status", "unknown"))
        return out, success, status

    def _solution(self, x: np.ndarray, p: np.ndarray, status: str, iters: int) -> StepSolution:
        assert self.calls is not None
        res, post, imp, q, vm, vp = self.calls.evaluate(x, p)
        return StepSolution(x[:3].copy(), x[3:].copy(), float(res[0]), post, imp, q, vm, vp,
                            status, iters)

    def at(self, x: np.ndarray, p: np.ndarray) -> StepSolution:
        """Evaluate (no solve) at a given x = (touchdown velocity, heights)."""
        return self._solution(np.asarray(x, dtype=float), p, "evaluated", 0)


def _buffered(certificate: ca.Function | None) -> BufferedFunction | None:
    """The buffered call of a certificate (None for none, or one that is generated code)."""
    if certificate is None or certificate.class_name() == "External":
        return None
    return BufferedFunction(certificate)


@dataclass(frozen=True, slots=True)
class _Buffered:
    """The buffered calls of an :class:`Algorithm2` (the certificate: a replacement
    solver's, unless it is generated code itself)."""

    evaluate: BufferedFunction
    certificate: BufferedFunction | None



def _diagnose(step: int, out: dict[str, Any], b: dict[str, np.ndarray]) -> str:
    """Name the step and the violated quantity of a failed solve."""
    g = np.array(out["g"]).ravel()
    worst, what = 0.0, "no constraint violated (solver did not converge)"
    for name, val, lo, hi in zip(CONSTRAINT_NAMES, g, b["lbg"], b["ubg"], strict=True):
        viol = max(lo - val, val - hi, 0.0)
        if viol > worst:
            worst, what = viol, f"{name} = {val:.4g} outside [{lo:.4g}, {hi:.4g}]"
    return f"step {step}: Algorithm 2 infeasible or unsolved; worst violation: {what}"


def _build(biped: Biped, stance: Stance, solver: str, options: dict[str, Any]) -> Algorithm2:
    """The NLP of :func:`~phasewalk.trajectory.algorithm2_nlp.build_problem` with an
    ``nlpsol`` solver of plugin ``solver`` and its ``options``."""
    problem, evaluate = build_problem(biped, stance)
    nlp = ca.nlpsol(f"algorithm2_{stance.value}", solver, problem, options)
    return Algorithm2(stance, problem, evaluate, nlp, solver)


def algorithm2(biped: Biped, stance: Stance, solver: SolverChoice = "ipopt",
               options: dict[str, Any] | None = None) -> Algorithm2:
    """The Algorithm 2 NLP of a robot and stance, built once and kept on the robot
    (``Biped.cached``); a replacement solver reuses the robot's NLP and KKT certificate, so
    pairing it is cheap.

    Args:
        biped: The robot.
        stance: Stance foot of the step (the landing foot is ``stance.other``).
        solver: ``nlpsol`` plugin name; or a solver Function of the same signature (e.g. a
            generated twin, see :meth:`Algorithm2.with_solver`), or a mapping from stance to
            such Functions or to prepared :class:`Algorithm2` objects, returned as they are
            (``options`` is then ignored).
        options: Solver options; None for :func:`default_options`.
    """
    if isinstance(solver, Mapping):
        solver = solver[stance]
    if isinstance(solver, Algorithm2):
        if solver.stance is not stance:
            raise TrajectoryError(solver.solver_name, "incompatible",
                                  f"an Algorithm 2 of the {solver.stance.value} stance given "
                                  f"for the {stance.value} stance")
        return solver
    if isinstance(solver, ca.Function):
        base = algorithm2(biped, stance)
        cert = biped.cached(f"algorithm2_kkt_{stance.value}",
                            lambda: nlp_certificate(base.problem,
                                                    f"algorithm2_kkt_{stance.value}"))
        buf = cast(BufferedFunction, biped.cached(
            f"algorithm2_kkt_{stance.value}_buffered",
            lambda: cast(ca.Function, BufferedFunction(cert))))
        return base.with_solver(solver, cert, buf)
    opts = default_options(solver) if options is None else options
    key = f"algorithm2_{stance.value}_{solver}_{sorted(opts.items())!r}"
    return cast(Algorithm2, biped.cached(key, lambda: _build(biped, stance, solver, opts)))
