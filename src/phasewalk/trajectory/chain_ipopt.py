"""The chained re-plan path for a solver that cannot be code-generated (IPOPT).

:class:`IpoptChain` computes what a generated chain of :mod:`phasewalk.trajectory.chain`
computes — per step the sole heights of the fixed point's start, one solve, the evaluation,
the KKT certificate, the heights' check, the curves and the certain reach check, then the next
step from the impact's swing velocity and trunk rates — with the same input and output
vectors, in Python around an ``nlpsol`` solver (e.g. IPOPT over compiled callbacks,
:func:`phasewalk.codegen.compiled_ipopt_algorithm2`), every other Function through a
preallocated buffer. So :func:`~phasewalk.trajectory.chain_run.run_chained` takes it as it
takes a generated chain: a step is accepted when the solver reports success and the KKT
certificate passes, it keeps its sole heights and its swing is within reach; every other step
goes to the step-by-step path (``nominal._run``), which does what it always did. It saves the
step-by-step path's Python (the pre-impact check before the solve, the fixed point's
bookkeeping, the reach check's numpy), not the solver's time.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from phasewalk.buffered import BufferedFunction
from phasewalk.kkt import nlp_certificate
from phasewalk.model import Biped
from phasewalk.packing import pack, unpack
from phasewalk.problem import Stance
from phasewalk.trajectory.algorithm2_nlp import parameter_entries
from phasewalk.trajectory.algorithm2_solver import Algorithm2
from phasewalk.trajectory.chain import (
    _LIFT_V,
    _N_CURVES,
    _N_OUT,
    _N_STEP,
    _SOLE,
    CHAIN_LENGTHS,
    STEP_INPUTS,
    STEP_OUTPUTS,
    TAIL_INPUTS,
    ChainedAlgorithm2,
    reach_function,
    sole_heights_function,
)
from phasewalk.trajectory.output_functions import step_curve_points

__all__ = ["IpoptChain", "ipopt_chained"]

_LIFT, _LANDING = parameter_entries("lift_off"), parameter_entries("landing")
_DURATION, _ADVANCE = parameter_entries("duration"), parameter_entries("swing_advance")


class IpoptChain:
    """n consecutive steps from ``first`` (alternating stance) solved by ``solvers``' nlpsol
    Functions, with a generated chain's inputs and outputs
    (:func:`~phasewalk.trajectory.chain.chain_function`).

    Args:
        biped: The robot.
        first: Stance of the first step.
        n: Number of steps.
        solvers: Algorithm 2 per stance whose solver reports statistics (``success``,
            ``return_status``).
        shared: Another chain of the same robot and solvers whose buffered Functions this one
            shares (they are called one at a time).

    Attributes:
        statuses: The solver's return status of each step solved in the last call.
        iterations: The solver's iterations of each step solved in the last call.
        multipliers: The solver's multipliers (lam_x, lam_g) of each step solved in the last
            call (for the records: the start of a later re-plan's solve of the same step).
    """

    __slots__ = ("_certificates", "_heights", "_reach", "biped", "first", "iterations",
                 "multipliers", "n", "solvers", "statuses")

    def __init__(self, biped: Biped, first: Stance, n: int,
                 solvers: Mapping[Stance, Algorithm2], shared: IpoptChain | None = None
                 ) -> None:
        self.biped, self.first, self.n, self.solvers = biped, first, n, solvers
        self.statuses: list[str] = []
        self.iterations: list[int] = []
        self.multipliers: list[tuple[np.ndarray, np.ndarray]] = []
        if shared is not None:
            self._heights, self._reach = shared._heights, shared._reach
            self._certificates = shared._certificates
            return
        self._heights = BufferedFunction(sole_heights_function())
        self._reach = {s: BufferedFunction(reach_function(biped, s)) for s in Stance}
        self._certificates = {s: BufferedFunction(nlp_certificate(
            a.problem, f"algorithm2_kkt_{s.value}")) for s, a in solvers.items()}

    def __call__(self, inputs: np.ndarray,
                 starts: Sequence[tuple[np.ndarray, np.ndarray] | None] | None = None
                 ) -> np.ndarray:
        """The chain's output vector for its input vector (see ``chain_function``);
        ``starts``: per step the multipliers (lam_x, lam_g) that start its solve with x0 (an
        old solution's, for IPOPT's primal-dual warm start), or None (none for any step)."""
        inp = np.asarray(inputs, dtype=float).ravel()
        tail = unpack(TAIL_INPUTS, inp, self.n * _N_STEP)
        patches, consts = tail["patches"], tail["consts"]
        bounds = {k: tail[k] for k in ("lbx", "ubx", "lbg", "ubg")}
        out = np.zeros(self.n * _N_OUT)
        self.statuses, self.iterations, self.multipliers = [], [], []
        lift_v = trunk_rate = None
        stance = self.first
        for j in range(self.n):
            step = unpack(STEP_INPUTS, inp, j * _N_STEP)
            p, sole, theta = step["p"].copy(), step["sole"].copy(), step["theta"].copy()
            x0, v0 = step["x0"], step["v0"]
            trunk0, trunk_v, tp = step["trunk0"], step["trunk_rate"], float(step["tp"][0])
            if lift_v is not None:
                p[_LIFT_V], sole[2] = lift_v, lift_v[0]
                trunk0, trunk_v = np.zeros(3), trunk_rate
            if sole[0]:
                (h0,) = self._heights(v0[0], sole, patches, consts)
                p[_SOLE] = h0
            a2 = self.solvers[stance]
            lam = None if starts is None else starts[j]
            sol = (a2.solver(x0=x0, p=p, **bounds) if lam is None else
                   a2.solver(x0=x0, p=p, lam_x0=lam[0], lam_g0=lam[1], **bounds))
            stats = a2.solver.stats()
            self.statuses.append(str(stats.get("return_status", "unknown")))
            self.iterations.append(int(stats.get("iter_count", -1)))
            self.multipliers.append((np.asarray(sol["lam_x"]).ravel(),
                                     np.asarray(sol["lam_g"]).ravel()))
            x = np.asarray(sol["x"]).ravel()
            ev = a2.calls.evaluate(x, p) if a2.calls is not None else []
            cert = self._certificates[stance](x, p, *self.multipliers[-1], **bounds)
            if not stats.get("success", False):
                cert = [np.array([np.inf])] * 3
            kept = 1.0
            if sole[0]:
                (h1,) = self._heights(x[0], sole, patches, consts)
                kept = float(np.array_equal(h1, p[_SOLE]))
            swing, trunk = step_curve_points(self.biped, p[_LIFT], p[_LIFT_V], p[_LANDING],
                                             x[:3], x[3:], p[_DURATION], trunk0, trunk_v, tp,
                                             p[_ADVANCE])
            curves = np.r_[swing.ravel(order="F"), trunk.ravel(order="F")]
            theta[-_N_CURVES:] = curves
            (reach,) = self._reach[stance](theta)
            out[j * _N_OUT:(j + 1) * _N_OUT] = pack(STEP_OUTPUTS, {
                "x": x, "p": p, "evaluation": np.concatenate(ev),
                "certificate": np.concatenate(cert), "kept": kept, "curves": curves,
                "reach": reach}, "IpoptChain output")
            if cert[0][0] == np.inf:  # the later steps are not read (run_chained stops here)
                break
            lift_v, trunk_rate = ev[1][6:9], ev[1][3:6]
            stance = stance.other
        return out


def ipopt_chained(biped: Biped, solvers: Mapping[Stance, Algorithm2],
                  lengths: tuple[int, ...] = CHAIN_LENGTHS) -> ChainedAlgorithm2:
    """``solvers`` (e.g. compiled IPOPT) with :class:`IpoptChain` chains of ``lengths``, for
    ``regenerate``/``complete``."""
    base = IpoptChain(biped, Stance.LEFT, lengths[0], solvers)
    chains = {(s, n): IpoptChain(biped, s, n, solvers, base) for s in Stance for n in lengths}
    return ChainedAlgorithm2(dict(solvers), chains)  # type: ignore[arg-type]
