r"""Consecutive Algorithm 2 steps in one native call: a re-plan's steps without Python between.

A re-plan regenerates steps k, k+1, … (:mod:`phasewalk.trajectory.regeneration`); step k+1's
NLP depends on step k's solution only through its lift-off swing velocity ṽ_Sw,k (an entry of
its parameter vector, and the start of its sole-clearance heights), everything else comes from
the plan. :func:`chain_function` is one ``casadi.Function`` whose graph chains, for n steps of
alternating stance,

    h⁰_j = h(v⁰_j; ṽ_Sw,j−1)            (sole heights of the fixed point's start, SoleGround)
    x_j  = sqpmethod_j(x0_j, p_j(ṽ_Sw,j−1, h⁰_j))   (the generated Algorithm 2 solver)
    (residual, ṽ_j, Λ_j, θ_j, θ̇⁻_j, θ̇⁺_j) = evaluate_j(x_j, p_j)
    KKT residuals of x_j, and whether h(x_j) = h⁰_j (the fixed point holds after one solve)

and is code-generated with the solvers it calls (:func:`chained_algorithm2`, the cached
compile of :func:`phasewalk.codegen.cached_library`). The re-plan path through it is
:func:`phasewalk.trajectory.chain_run.run_chained`: it packs the steps' parameters from the
plan as ``nominal._run`` does, makes one call per chunk of steps (``CHAIN_LENGTHS``), accepts
a step when it is certified (the same KKT tolerances as :meth:`Algorithm2.solve`), keeps its
sole heights and its swing is within reach (the same check as ``_run``), and hands every step
from the first one that is not accepted on to ``_run``, which then does what it always did
(the restart, the other starts and swing shapes, its error messages). So the chained path
gives the Python path's solutions whenever it accepts a step (the same generated solver from
the same start, to rounding), and the Python path's behaviour otherwise.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from phasewalk.exceptions import ProblemError
from phasewalk.kkt import nlp_certificate
from phasewalk.model import Biped
from phasewalk.model.ik import leg_geometry
from phasewalk.packing import Layout, layout_names, layout_size, unpack
from phasewalk.problem import Stance, Trajectory
from phasewalk.trajectory.algorithm2_nlp import (
    EVALUATION,
    N_G,
    N_PARAMETERS,
    N_X,
    SOLE_PHASES,
    SOLE_REACH_MARGIN,
    parameter_entries,
)
from phasewalk.trajectory.algorithm2_solver import Algorithm2, algorithm2
from phasewalk.trajectory.chain_solve import (
    _FAR,
    _N_SOLE,
    LEAST_SLACK_ROWS,
    MAX_PATCHES,
    RETRIED,
    SOLVED,
    SUBSET_ROWS,
    FirstSolve,
    first_solve_problem,
    least_slack_selection,
    retry_function,
    subset_first_function,
)
from phasewalk.trajectory.curves import CLEARANCE_WINDOW
from phasewalk.trajectory.output_functions import (
    _LIMIT_TOL,
    _SINGULAR,
    STEP_REFERENCE,
    curve_points,
    ik_check,
    step_samples,
)
from phasewalk.trajectory.sole import _RAMP, _ankle_x_matrix, ground_patches

__all__ = ["CHAIN_LENGTHS", "CURVES", "LEAST_SLACK_ROWS", "MAX_PATCHES", "STEP_INPUTS",
           "STEP_OUTPUTS", "SUBSET_ROWS", "TAIL_INPUTS", "ChainedAlgorithm2", "FirstSolve",
           "chain_function", "chained_algorithm2", "least_slack_selection", "reach_function",
           "retry_function", "sole_heights_function", "subset_first_function"]

CHAIN_LENGTHS = (1, 2, 3)
"""Numbers of consecutive steps one generated call solves (per starting stance); a longer
run of steps is split into calls of the longest that fits."""
_N_P = N_PARAMETERS
_N_EVAL = layout_size(EVALUATION)
_N_REF = layout_size(STEP_REFERENCE)
CURVES: Layout = STEP_REFERENCE[[n for n, _ in STEP_REFERENCE].index("swing_control"):]
"""The curves' entries of θ_k, its last (``STEP_REFERENCE`` from ``swing_control``): the
swing's and the trunk's Bézier control points (3 × 7 and 3 × 6, column-major) [m, rad], the
chain's ``curves`` output per step."""
_N_CURVES = layout_size(CURVES)

STEP_INPUTS: Layout = (
    ("p", _N_P), ("x0", N_X), ("v0", 3), ("sole", _N_SOLE), ("theta", _N_REF),
    ("trunk0", 3), ("trunk_rate", 3), ("tp", 1), ("at_old", 1),
)
"""A chain's inputs per step (:func:`chain_function`): the parameter vector p, x0, the sole
heights' start velocity v⁰ [m/s], the sole data (has_sole, lift x [m], lift ẋ [m/s], landing
x [m], T [s], has_window), θ_k (``STEP_REFERENCE``, the curves' entries unread), the trunk's
start angles [rad] and rates [rad/s], t_p − ζ_{k−1} [s], 1 when x0 is the old solution."""
TAIL_INPUTS: Layout = (
    ("patches", 3 * MAX_PATCHES), ("consts", 3), ("lbx", N_X), ("ubx", N_X), ("lbg", N_G),
    ("ubg", N_G),
)
"""A chain's inputs after its steps': the ground patches (``MAX_PATCHES``×3, column-major)
[m], (R [m], c [m], ankle clearance [m]) and the NLP's bounds."""
STEP_OUTPUTS: Layout = (
    ("x", N_X), ("p", _N_P), ("evaluation", _N_EVAL), ("certificate", 3), ("kept", 1),
    ("curves", _N_CURVES), ("reach", 1),
)
"""A chain's outputs per step: x, p, the evaluation (``EVALUATION``), the KKT residuals
(primal, dual, complementarity), 1 when the step keeps its sole heights, the swing's and the
trunk's control points (:data:`CURVES`) [m, rad], 1 when its swing is certainly within
reach."""
_N_OUT = layout_size(STEP_OUTPUTS)
_N_STEP = layout_size(STEP_INPUTS)
_N_TAIL = layout_size(TAIL_INPUTS)
_REACH_SAMPLES = 11  # as nominal._check_reach

_LIFT_V, _SOLE = parameter_entries("lift_off_velocity"), parameter_entries("sole_heights")


def sole_heights_function() -> ca.Function:
    """:meth:`SoleGround.heights` as one SX Function ``sole_heights``: inputs ``v_td_x`` (the
    touchdown velocity's x [m/s]), ``sole`` = (has_sole, lift x, lift ẋ, landing x, T,
    has_window), ``patches`` (``MAX_PATCHES``×3) and ``consts`` = (R, c, ankle clearance);
    output ``h``, the heights at ``SOLE_PHASES`` [m] (24), for the first (even) swing shape."""
    v_td_x, sole = ca.SX.sym("v_td_x"), ca.SX.sym("sole", _N_SOLE)
    patches, consts = ca.SX.sym("patches", MAX_PATCHES, 3), ca.SX.sym("consts", 3)
    t = sole[4]
    x = ca.DM(_ankle_x_matrix()) @ ca.vertcat(sole[1], t * sole[2], sole[3], t * v_td_x)
    n = len(SOLE_PHASES)
    step = ca.fabs(x[1:] - x[:-1])
    travel = ca.fmax(ca.vertcat(step[0], step), ca.vertcat(step, step[n - 2]))

    def highest(reach: ca.SX) -> ca.SX:
        rows = []
        for j in range(n):
            over = ca.logic_and(patches[:, 1] > x[j] - reach[j], patches[:, 0] < x[j] + reach[j])
            rows.append(ca.mmax(ca.if_else(over, patches[:, 2], -_FAR)))
        return ca.vertcat(*rows)

    h = highest(consts[0] + travel) + consts[1] * ca.DM(_RAMP)
    s = np.asarray(SOLE_PHASES)
    gap = s[1] - s[0]
    inside = ((s > CLEARANCE_WINDOW[0] - 1e-12) & (s < CLEARANCE_WINDOW[1] + gap + 1e-12))
    ankle = highest(travel) + consts[2]
    rows = [ca.if_else(sole[5], ca.fmax(h[j], ankle[j]), h[j]) if inside[j] else h[j]
            for j in range(n)]
    return ca.Function("sole_heights", [v_td_x, sole, patches, consts], [ca.vertcat(*rows)],
                       ["v_td_x", "sole", "patches", "consts"], ["h"])


def reach_function(biped: Biped, stance: Stance) -> ca.Function:
    """The checks of ``output_functions.unreachable_samples`` at ``nominal._check_reach``'s
    samples as one SX Function ``reach_<stance>``: input ``theta`` (a step's θ_k); output 1
    when every sample certainly passes (finite, within the joint limits and the leg's reach,
    and the lower bound |det J| / ‖J‖_F² of each leg Jacobian's smallest singular value at
    least the singularity threshold), else 0 (the caller then runs the exact check, whose SVD
    may still pass it)."""
    n = _REACH_SAMPLES
    theta = ca.SX.sym("theta", _N_REF)
    ts = ca.linspace(theta[0], theta[1], n).T
    pos, vel, _ = step_samples(n)(ts, theta)
    out = ik_check(biped, stance, n)(pos, vel, theta[8:11])
    ok = []
    lo, hi = np.asarray(biped.joint_lower), np.asarray(biped.joint_upper)
    for k in range(n):
        col = out[:, k]
        conds = [ca.logic_and(col[i] == col[i], ca.fabs(col[i]) < np.inf)
                 for i in range(col.numel())]
        conds += [ca.logic_and(col[6 + i] >= lo[i] - _LIMIT_TOL, col[6 + i] <= hi[i] + _LIMIT_TOL)
                  for i in range(6)]
        for side, row in ((stance, 24), (stance.other, 36)):
            g = leg_geometry(biped, side)
            conds += [col[row] <= g.thigh + g.shank + 1e-12, col[row + 1] >= 1e-9]
            jac = ca.reshape(col[row + 3:row + 12], 3, 3)
            bound = ca.fabs(ca.det(jac)) / ca.fmax(ca.sumsqr(jac), 1e-300)
            conds.append(bound >= _SINGULAR)
        ok.append(ca.mmin(ca.vertcat(*conds)))
    return ca.Function(f"reach_{stance.value}", [theta], [ca.mmin(ca.vertcat(*ok))],
                       ["theta"], ["ok"])


def chain_function(biped: Biped, first: Stance, n: int, solvers: Mapping[Stance, Algorithm2],
                   name: str | None = None,
                   subsets: Mapping[Stance, tuple[ca.Function, int]] | None = None,
                   retry: bool = True) -> ca.Function:
    """The n-step chain of the module docstring as one Function.

    Args:
        biped: The robot.
        first: Stance of the first step (they alternate).
        n: Number of steps.
        solvers: Per stance the (symbolic, code-generatable) Algorithm 2 whose ``solver``
            and ``evaluate`` the chain calls.
        name: Function name; None for ``algorithm2_chain_<first>_<n>``.
        subsets: Per stance the solver of ``row_subset_problem`` (or
            ``sole_subset_problem``; :class:`FirstSolve`) and its k: each step first solves
            with only the k rows of least slack at its start (QPs of k instead of 43 rows;
            or the 19 rows before the sole rows and the k sole rows), the full NLP only
            when that point fails the full KKT certificate. None: the full NLP.
        retry: Whether a step whose solve is not certified restarts from its iterate
            (``Algorithm2.solve``'s restart; with ``subsets`` through the subset-first solve
            from there) and a step whose solution does not keep its sole
            heights solves once more for its own heights, warm (the fixed point's second
            pass), as the step-by-step path does (:func:`retry_function`).

    Returns:
        Function with one input ``inputs`` (dense: per step :data:`STEP_INPUTS`, whose θ_k
        curve entries are unread, whose trunk start and rates are read for the first step
        only (the later ones' come from the impacts) and whose ``at_old`` is read with
        ``subsets`` only; then :data:`TAIL_INPUTS`) and one output ``outputs`` (per step
        :data:`STEP_OUTPUTS`, its reach entry :func:`reach_function`'s).
    """
    inp = ca.MX.sym("inputs", n * _N_STEP + layout_size(TAIL_INPUTS))
    tail = unpack(TAIL_INPUTS, inp, n * _N_STEP)
    patches = ca.reshape(tail["patches"], MAX_PATCHES, 3)
    consts, lbx, ubx, lbg, ubg = (tail[k] for k in ("consts", "lbx", "ubx", "lbg", "ubg"))
    outs, lift_v, trunk_rate = [], None, None
    stance = first
    heights = sole_heights_function()
    curves = curve_points()
    reach = {st: reach_function(biped, st) for st in Stance}
    certs = {st: nlp_certificate(a.problem, f"algorithm2_kkt_{st.value}")
             for st, a in solvers.items()}
    firsts = None if subsets is None else {
        st: subset_first_function(subsets[st], solvers[st], certs[st]) for st in Stance}
    retries = {st: retry_function(solvers[st], certs[st], heights,
                                  None if firsts is None else firsts[st])
               for st in Stance} if retry else None
    for j in range(n):
        a2 = solvers[stance]
        step = unpack(STEP_INPUTS, inp, j * _N_STEP)
        p, x0, v0, sole, theta = (step[k] for k in ("p", "x0", "v0", "sole", "theta"))
        trunk0, trunk_v, tp, at_old = (step[k] for k in ("trunk0", "trunk_rate", "tp", "at_old"))
        if lift_v is not None:
            p = ca.vertcat(p[:_LIFT_V.start], lift_v, p[_LIFT_V.stop:])
            sole = ca.vertcat(sole[:2], lift_v[0], sole[3:])
            trunk0, trunk_v = ca.MX.zeros(3), trunk_rate
        h0 = heights(v0[0], sole, patches, consts)
        p = ca.vertcat(p[:_SOLE.start], ca.if_else(sole[0], h0, p[_SOLE]))
        if subsets is None:
            sol = a2.solver(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
            x, lam_x, lam_g = sol["x"], sol["lam_x"], sol["lam_g"]
        else:
            both = unpack(SOLVED, firsts[stance](x0, p, lbx, ubx, lbg, ubg, at_old))
            x, lam_x, lam_g = both["x"], both["lam_x"], both["lam_g"]
        if retries is not None:
            # Algorithm2.solve's restart, then the sole heights' second pass (both only when
            # needed; retry_function)
            y = unpack(RETRIED, retries[stance](ca.vertcat(x, lam_x, lam_g), p, lbx, ubx, lbg,
                                                ubg, sole, patches, consts, h0))
            x, lam_x, lam_g, p, h0 = (y[k] for k in ("x", "lam_x", "lam_g", "p", "h"))
        ev = a2.evaluate(x, p)
        cert = certs[stance](x, p, lam_x, lam_g, lbx, ubx, lbg, ubg)
        h1 = heights(x[0], sole, patches, consts)
        kept = ca.if_else(sole[0], ca.mmin(h1 == h0), 1)
        pv = parameter_entries
        swing, trunk = curves(p[pv("lift_off")], p[pv("lift_off_velocity")], p[pv("landing")],
                              x[:3], x[3:], p[pv("duration")], trunk0, trunk_v, tp,
                              p[pv("swing_advance")])
        cv = ca.vertcat(ca.vec(swing), ca.vec(trunk))
        theta = ca.vertcat(theta[:_N_REF - _N_CURVES], cv)
        outs += [x, p, *ev, *cert, kept, cv, reach[stance](theta)]
        lift_v, trunk_rate = ev[1][6:9], ev[1][3:6]
        stance = stance.other
    return ca.Function(name or f"algorithm2_chain_{first.value}_{n}", [inp],
                       [ca.vertcat(*outs)], ["inputs"], ["outputs"])


@dataclass(frozen=True, slots=True, eq=False)
class ChainedAlgorithm2(Mapping[Stance, Algorithm2]):
    """Algorithm 2 per stance (the generated twins, for the steps the chain does not accept)
    plus the generated chains: a ``solver`` for ``generate``/``regenerate``/``complete``, which
    take the chained path (:func:`~phasewalk.trajectory.chain_run.run_chained`) with it.

    Attributes:
        solvers: Algorithm 2 per stance.
        chains: The chain per (first stance, number of steps): a generated Function, or an
            :class:`~phasewalk.trajectory.chain_ipopt.IpoptChain` (same inputs and outputs).
    """

    solvers: Mapping[Stance, Algorithm2]
    chains: Mapping[tuple[Stance, int], Callable[[np.ndarray], Any]] = field(repr=False)
    _tails: dict[tuple[bytes, Trajectory, float], tuple[np.ndarray, np.ndarray] | None] = \
        field(default_factory=dict, repr=False)
    _inputs: dict[int, np.ndarray] = field(default_factory=dict, repr=False)

    def inputs(self, n: int, tail: np.ndarray) -> np.ndarray:
        """The input vector of an n-step chain, kept for the next call (one per n: the
        re-plan path writes its steps' entries in place, :data:`STEP_INPUTS` from entry 0,
        instead of joining new arrays each event), its :data:`TAIL_INPUTS` set to ``tail``.
        Valid until the next call for the same n (one re-plan at a time, as the generated
        code's one work memory per function allows).

        Raises:
            ProblemError: If ``tail`` is not :data:`TAIL_INPUTS`' size.
        """
        if tail.shape != (_N_TAIL,):
            raise ProblemError("chain tail inputs", f"shape {tail.shape}",
                               f"must have {_N_TAIL} entries ({layout_names(TAIL_INPUTS)})")
        buf = self._inputs.get(n)
        if buf is None:
            buf = self._inputs[n] = np.zeros(n * _N_STEP + _N_TAIL)
        buf[n * _N_STEP:] = tail
        return buf

    def tail(self, ground: np.ndarray, settings: Trajectory, sole_length: float
             ) -> tuple[np.ndarray, np.ndarray] | None:
        """The ground's patches and the inputs after the steps' (patches, R, c, ankle
        clearance, bounds) for a ground and settings, kept for the next call (a walk's
        re-plans share them), or None for a ground of more than ``MAX_PATCHES`` patches."""
        key = (np.ascontiguousarray(ground, float).tobytes(), settings, sole_length)
        if key not in self._tails:
            if len(self._tails) >= 8:  # a few grounds and settings at a time
                self._tails.clear()
            padded = _patches(ground)
            b = Algorithm2.bounds(settings)
            self._tails[key] = None if padded is None else (ground_patches(ground), np.concatenate(
                [padded.ravel(order="F"),
                 [sole_length / 2 + SOLE_REACH_MARGIN, settings.sole_clearance,
                  settings.clearance], b["lbx"], b["ubx"], b["lbg"], b["ubg"]]))
        return self._tails[key]

    def __getitem__(self, stance: Stance) -> Algorithm2:
        return self.solvers[stance]

    def __iter__(self) -> Iterator[Stance]:
        return iter(self.solvers)

    def __len__(self) -> int:
        return len(self.solvers)


def chained_algorithm2(biped: Biped, lengths: tuple[int, ...] = CHAIN_LENGTHS,
                       first: FirstSolve = FirstSolve.ALL_ROWS,
                       rows: int | None = None) -> ChainedAlgorithm2:
    """The generated Algorithm 2 twins and chains of a robot, from one cached library
    (``phasewalk.codegen.cached_library``: compiled once per source, ~1–2 min).

    Args:
        biped: The robot.
        lengths: The chains' step counts.
        first: The chains' first solve from a step's old solution (:class:`FirstSolve`:
            the rows of least slack among all, the default; the session-6 sole rows; or the
            full NLP only).
        rows: Its k (None: the choice's default, :func:`first_solve_problem`).

    Raises:
        ProblemError: ``rows`` not allowed for ``first`` (:func:`first_solve_problem`).
        CodegenError: If there is no C compiler or generating or compiling fails (callers
            fall back with ``phasewalk.codegen.compiled_or_fallback``).
    """
    from phasewalk.codegen import algorithm2_sqp_options, cached_library

    opts = algorithm2_sqp_options()
    sym = {s: algorithm2(biped, s, "sqpmethod", opts) for s in Stance}
    chosen = first_solve_problem(first, rows)
    subsets = None if chosen is None else {
        s: (ca.nlpsol(f"algorithm2_subset_{s.value}", "sqpmethod",
                      chosen[0](a.problem, chosen[1]), opts), chosen[1])
        for s, a in sym.items()}
    chains = [chain_function(biped, s, n, sym, subsets=subsets) for s in Stance
              for n in lengths]
    lib = cached_library([*(a.solver for a in sym.values()), *chains], "phasewalk_chain")
    twins = {s: algorithm2(biped, s, lib.load(a.solver.name())) for s, a in sym.items()}
    loaded = {(s, n): lib.load(f"algorithm2_chain_{s.value}_{n}") for s in Stance
              for n in lengths}
    return ChainedAlgorithm2(twins, loaded)


def _patches(ground: np.ndarray) -> np.ndarray | None:
    """The ground's patches padded to ``MAX_PATCHES`` rows (±inf as ±``_FAR``; padding never
    overlaps a swing), or None if there are more."""
    p = ground_patches(ground)
    if len(p) > MAX_PATCHES:
        return None
    p = np.clip(p, -_FAR, _FAR)
    pad = np.tile([_FAR, _FAR, -_FAR], (MAX_PATCHES - len(p), 1))
    return np.vstack([p, pad])
