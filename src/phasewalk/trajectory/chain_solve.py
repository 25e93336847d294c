"""How a chained step solves (:mod:`phasewalk.trajectory.chain`): the subset-first solve
and the step-by-step path's retries, as generatable Functions.

From its old solution a step first solves the NLP with only the rows of least slack there
(:class:`FirstSolve`: :func:`row_subset_problem`, ``LEAST_SLACK_ROWS`` among all its rows;
or, as in session 6, every row before the sole rows and the sole rows of least slack,
:func:`~phasewalk.trajectory.algorithm2_nlp.sole_subset_problem`; :func:`subset_first_function`),
kept when the full NLP's KKT certificate accepts it; then, as ``Algorithm2.solve`` and the
sole heights' fixed point do, an uncertified solve restarts from its iterate (through the
same subset-first solve, from that iterate) and a solution
that does not keep its heights solves once more for its own (:func:`retry_function`). Every
alternative is a ``Function.if_else`` branch, evaluated only when taken.
"""

from __future__ import annotations

from collections.abc import Callable
from enum import Enum

import casadi as ca

from phasewalk.exceptions import ProblemError
from phasewalk.packing import Layout
from phasewalk.trajectory.algorithm2_nlp import (
    N_G,
    N_PARAMETERS,
    N_X,
    SOLE_PHASES,
    sole_subset_problem,
)
from phasewalk.trajectory.algorithm2_solver import (
    COMPLEMENTARITY_TOL,
    PRIMAL_TOL,
    STATIONARITY_TOL,
    Algorithm2,
)

__all__ = ["LEAST_SLACK_ROWS", "MAX_PATCHES", "RETRIED", "SOLVED", "SUBSET_ROWS", "FirstSolve",
           "first_solve_problem", "least_slack_selection", "retry_function",
           "row_subset_problem", "subset_first_function"]

MAX_PATCHES = 24
"""Ground patches the generated heights take (padded); a ground with more is not chained."""
SUBSET_ROWS = 3
"""Sole rows k of a chained step's first solve from the old solution with
``chained_algorithm2(..., FirstSolve.SOLE_ROWS)`` (the session-6 first solve: the rows
before the sole rows and k sole rows; the re-planned step and the next). Measured on the
re-plan bench's 30 such solves (symbolic sqpmethod): k = 2–6 all give points the full NLP's
certificate accepts on 29 (the 30th fails with all rows too), 0.88–0.97 against 1.40 ms per
solve, the same points to 2.3e-10."""

LEAST_SLACK_ROWS = 6
"""Rows k of a chained step's first solve from its old solution among all 43 of its NLP (the
default of :func:`~phasewalk.trajectory.chain.chained_algorithm2`, :func:`row_subset_problem`;
session 8). Measured on the re-plan bench's 16 pushes (32 solves of the re-planned step and
the next, symbolic sqpmethod): 2–5 rows are active at the solutions (the lift-off swing
velocity's z, one reach row, the landing slope, one to three sole rows), always among the 5
of least slack at the old solution; with k = 6 the same 31 solves are certified as with the
19 + 3 rows of :data:`SUBSET_ROWS` (the 32nd fails with both and restarts), in the same
iterations, the same points to 3.9e-13, on QPs of 6 instead of 22 rows."""

SOLVED: Layout = (("x", N_X), ("lam_x", N_X), ("lam_g", N_G))
"""The output of :func:`subset_first_function`: a step's x and multipliers λ_x, λ_g."""
RETRIED: Layout = (*SOLVED, ("p", N_PARAMETERS), ("h", len(SOLE_PHASES)))
"""The output of :func:`retry_function`: :data:`SOLVED`, then the step's p and sole heights
[m]."""



class FirstSolve(Enum):
    """Which NLP a chained step solves first from its old solution
    (:func:`~phasewalk.trajectory.chain.chained_algorithm2`, :func:`first_solve_problem`).

    Attributes:
        ALL_ROWS: The k rows of least slack among all 43 (:func:`row_subset_problem`;
            k = :data:`LEAST_SLACK_ROWS` by default; session 8, the chains' default).
        SOLE_ROWS: Every row before the sole rows and the k sole rows of least slack
            (``sole_subset_problem``; k = :data:`SUBSET_ROWS` by default; session 6).
        FULL: The full NLP only (no subset solve).
    """

    ALL_ROWS = "all_rows"
    SOLE_ROWS = "sole_rows"
    FULL = "full"


def first_solve_problem(first: FirstSolve, rows: int | None = None
                        ) -> tuple[Callable[[dict[str, ca.SX], int], dict[str, ca.SX]], int] | None:
    """The subset problem builder and its k of ``first`` (None for :attr:`FirstSolve.FULL`).

    Args:
        first: The first solve.
        rows: k (None: :data:`LEAST_SLACK_ROWS` for ALL_ROWS, :data:`SUBSET_ROWS` for
            SOLE_ROWS).

    Raises:
        ProblemError: ``rows`` given with FULL, or not within 1 .. the rows chosen from (43
            or the 24 sole rows).
    """
    if first is FirstSolve.FULL:
        if rows is not None:
            raise ProblemError("chained_algorithm2 rows", rows,
                               "must be None with FirstSolve.FULL (no subset solve)")
        return None
    build, k, n = (row_subset_problem, LEAST_SLACK_ROWS, N_G) if first is FirstSolve.ALL_ROWS \
        else (sole_subset_problem, SUBSET_ROWS, len(SOLE_PHASES))
    k = k if rows is None else rows
    if not 1 <= k <= n:
        raise ProblemError("chained_algorithm2 rows", k,
                           f"must be 1 .. {n} (the rows {first.value} chooses from)")
    return build, k


_N_SOLE = 6  # has_sole, lift x, lift ẋ, landing x, T, has_window
_FAR = 1e9  # [m] stands for ±inf in the generated patches


def row_subset_problem(problem: dict[str, ca.SX], k: int) -> dict[str, ca.SX]:
    """The NLP with only k of its constraint rows, chosen by a parameter: g = S g, S a k × 43
    selection matrix (one 1 per row) appended to p (column-major), the rows' bounds the
    selected rows' own (:func:`subset_first_function`). As
    :func:`~phasewalk.trajectory.algorithm2_nlp.sole_subset_problem` (which keeps every row
    before the sole rows) over all rows: a point it solves is the full NLP's solution when
    it passes the full NLP's KKT certificate with the dropped rows' multipliers zero.

    Args:
        problem: The Algorithm 2 problem dict (:attr:`Algorithm2.problem`).
        k: Number of rows kept.

    Returns:
        The problem dict {x, p, f, g}.
    """
    g = problem["g"]
    select = ca.SX.sym("rows", k, g.numel())
    return {"x": problem["x"], "p": ca.vertcat(problem["p"], ca.vec(select)),
            "f": problem["f"], "g": select @ g}


def least_slack_selection(k: int, n: int = len(SOLE_PHASES)) -> ca.Function:
    """``least_slack_selection``: the k × n selection matrix (:func:`sole_subset_problem`,
    :func:`row_subset_problem`) of the k rows with the smallest slack (the first of equal
    ones), from the slacks of the n rows chosen from (by default the 24 sole rows'; all 43
    for :func:`row_subset_problem`)."""
    slack = ca.SX.sym("slack", n)
    rows, masked = [], slack
    for _ in range(k):
        least = ca.mmin(masked)
        taken, first = ca.SX(0), []
        for j in range(slack.numel()):
            pick = (masked[j] == least) * (1 - taken)
            first.append(pick)
            taken = taken + pick
        pick = ca.vertcat(*first)
        rows.append(pick.T)
        masked = masked + pick * _FAR
    return ca.Function("least_slack_selection", [slack], [ca.vertcat(*rows)], ["slack"],
                       ["select"])


def subset_first_function(subset: tuple[ca.Function, int], a2: Algorithm2,
                          cert: ca.Function) -> ca.Function:
    """``subset_first_<stance>``: x, λ_x, λ_g (one vector) of one step from inputs x0, p,
    lbx, ubx, lbg, ubg and ``at_old``. When x0 is the step's old solution (``at_old`` = 1),
    the NLP with k rows of least slack at x0 (``subset`` = (its solver, k)): a solver of
    :func:`row_subset_problem`, the k of least slack among all 43 rows (the default,
    :attr:`FirstSolve.ALL_ROWS`), or of
    :func:`~phasewalk.trajectory.algorithm2_nlp.sole_subset_problem`, every row before the
    sole rows and the k sole rows of least slack (:attr:`FirstSolve.SOLE_ROWS`); the slack of
    a row is min(g − lbg, ubg − g) in the row's own unit (m/s for the swing velocities, the
    normalized leg reach, m for the heights and the sole's CoP rows), not normalized: the
    slacks only choose which rows are tried, and the point is accepted only by the full NLP's
    certificate (a row wrongly dropped costs a second subset solve or the full one, never a
    different answer), and on the bench's 16 pushes the rows active at the solutions were
    always among the 5 of least slack (:data:`LEAST_SLACK_ROWS` = 6 keeps one spare). The point is
    accepted when it passes the full NLP's KKT certificate (the tolerances of
    ``Algorithm2.solve``); when it fails, the same subset solve once more from that point
    (with the rows of least slack there: a dropped row it violates comes first), accepted
    likewise; else, and when x0 is not the old solution, the full NLP's solve from x0 (the
    step-by-step path's solve). (Measured on the bench's one push whose step 4 fails its
    first 6-row point, +0.25 m/s at 30 % of step 3: the second subset solve is certified in
    9 iterations at the point the full solve's stall and restart reached, to 2e-16, without
    the full NLP's 3 stalled iterations on 43-row QPs.) Each branch is a called Function
    (``Function.if_else``), so only the one taken is evaluated. (From a naive start the rows
    of least slack are seldom those active at the solution: measured, the whole horizon took
    12.6 instead of 9.1 ms.)"""
    solver, k = subset
    problem = a2.problem
    nx, ng = problem["x"].numel(), problem["g"].numel()
    n_p = problem["p"].numel()
    width = (solver.numel_in("p") - n_p) // k  # the rows it chooses from: the sole rows, or all
    if width not in (len(SOLE_PHASES), ng) or solver.numel_in("p") != n_p + k * width:
        raise ProblemError("subset solver p", solver.numel_in("p"),
                           f"must be n_p + k·{len(SOLE_PHASES)} = "
                           f"{n_p + k * len(SOLE_PHASES)} (k = {k} of the sole rows) or "
                           f"n_p + k·{ng} = {n_p + k * ng} (of all rows), n_p = {n_p}: "
                           f"{solver.name()}")
    head = ng - width
    x0, p = ca.MX.sym("x0", nx), ca.MX.sym("p", n_p)
    lbx, ubx = ca.MX.sym("lbx", nx), ca.MX.sym("ubx", nx)
    lbg, ubg = ca.MX.sym("lbg", ng), ca.MX.sym("ubg", ng)
    args = [x0, p, lbx, ubx, lbg, ubg]
    full = a2.solver(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    full_fn = ca.Function(f"full_{a2.stance.value}", args,
                          [ca.vertcat(full["x"], full["lam_x"], full["lam_g"])])
    rows = ca.Function("chosen_rows", [problem["x"], problem["p"]], [problem["g"][head:]])
    g0 = rows(x0, p)
    select = least_slack_selection(k, width)(ca.fmin(g0 - lbg[head:], ubg[head:] - g0))
    lo, hi = (ca.if_else(select, ca.repmat(b[head:].T, k, 1), fill)  # the selected rows'
              for b, fill in ((lbg, -ca.inf), (ubg, ca.inf)))           # bounds, per row
    sub = solver(x0=x0, p=ca.vertcat(p, ca.vec(select)), lbx=lbx, ubx=ubx,
                 lbg=ca.vertcat(lbg[:head], *(ca.mmax(lo[i, :]) for i in range(k))),
                 ubg=ca.vertcat(ubg[:head], *(ca.mmin(hi[i, :]) for i in range(k))))
    lam_g = ca.vertcat(sub["lam_g"][:head], select.T @ sub["lam_g"][head:])
    once = ca.Function(f"subset_once_{a2.stance.value}", args, [
        ca.vertcat(sub["x"], sub["lam_x"], lam_g),
        _ok(cert, sub["x"], p, sub["lam_x"], lam_g, (lbx, ubx, lbg, ubg))])
    y = ca.MX.sym("y", 2 * nx + ng)
    keep = ca.Function("keep", [y, *args], [y])
    full_y = ca.Function("full_y", [y, *args], [full_fn(*args)])
    pick = ca.Function.if_else(f"subset_or_full_{a2.stance.value}", keep, full_y)
    # a rejected point (a dropped row violated there): once more from it, with the rows of
    # least slack there (the violated ones first), before the full NLP from x0
    y2, ok2 = once(y[:nx], p, lbx, ubx, lbg, ubg)
    again = ca.Function("subset_again", [y, *args], [pick(ok2, y2, *args)])
    y1, ok1 = once(*args)
    first = ca.Function(f"subset_{a2.stance.value}", args, [ca.Function.if_else(
        f"subset_or_again_{a2.stance.value}", keep, again)(ok1, y1, *args)])
    at_old = ca.MX.sym("at_old")
    start = ca.Function.if_else(f"subset_at_old_{a2.stance.value}", first, full_fn)
    return ca.Function(f"subset_first_{a2.stance.value}", [*args, at_old],
                       [start(at_old, *args)])


def _ok(cert: ca.Function, x: ca.MX, p: ca.MX, lam_x: ca.MX, lam_g: ca.MX,
        bounds: tuple[ca.MX, ...]) -> ca.MX:
    """1 when the point passes the KKT certificate at ``Algorithm2.solve``'s tolerances."""
    primal, dual, comp = cert(x, p, lam_x, lam_g, *bounds)
    return ca.logic_and(ca.logic_and(primal <= PRIMAL_TOL, dual <= STATIONARITY_TOL),
                        comp <= COMPLEMENTARITY_TOL)


def retry_function(a2: Algorithm2, cert: ca.Function, heights: ca.Function,
                   first: ca.Function | None = None) -> ca.Function:
    """``retry_<stance>``: what the step-by-step path does after a step's first solve, for
    the two cases measured on the re-plan bench (its p99): inputs y = (x, λ_x, λ_g) of the
    first solve, p, lbx, ubx, lbg, ubg, the sole data, patches and constants
    (:func:`sole_heights_function`) and the heights h⁰ solved with; output (x, λ_x, λ_g, p,
    h) of the step. When y is not certified: the solve restarted from its x without
    multipliers (``Algorithm2.solve``), through ``first`` (the step's
    :func:`subset_first_function`, as if x were an old solution: the k sole rows of least
    slack there, the full NLP only when that point fails the full certificate) when given
    (measured on the bench's restart, +0.25 m/s at 30 % of step 3: the same 9 SQP iterations
    to the same point, 9e-17, on QPs of 28 instead of 49 rows). Then, when the step has sole
    rows and its solution's
    heights h¹ are not h⁰: the solve for h¹ from that solution with its multipliers (the
    second pass of ``sole_heights_fixed_point``), with p and h the second pass's. Each is a
    ``Function.if_else`` branch, evaluated only when taken; whatever still fails (a third
    pass, the cold start, other swing shapes) the caller's check hands to the step-by-step
    path."""
    problem = a2.problem
    nx, ng, n_p = problem["x"].numel(), problem["g"].numel(), problem["p"].numel()
    y, p = ca.MX.sym("y", 2 * nx + ng), ca.MX.sym("p", n_p)
    lbx, ubx = ca.MX.sym("lbx", nx), ca.MX.sym("ubx", nx)
    lbg, ubg = ca.MX.sym("lbg", ng), ca.MX.sym("ubg", ng)
    sole, patches = ca.MX.sym("sole", _N_SOLE), ca.MX.sym("patches", MAX_PATCHES, 3)
    consts, h0 = ca.MX.sym("consts", 3), ca.MX.sym("h0", len(SOLE_PHASES))
    bounds = (lbx, ubx, lbg, ubg)
    args = [y, p, *bounds]

    def out(sol: dict[str, ca.MX]) -> ca.MX:
        return ca.vertcat(sol["x"], sol["lam_x"], sol["lam_g"])

    keep = ca.Function("keep_y", args, [y])
    restart = ca.Function("restart", args, [out(a2.solver(
        x0=y[:nx], p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)) if first is None else
        first(y[:nx], p, lbx, ubx, lbg, ubg, 1)])
    ok = _ok(cert, y[:nx], p, y[nx:2 * nx], y[2 * nx:], bounds)
    y1 = ca.Function.if_else(f"restart_{a2.stance.value}", keep, restart)(ok, *args)
    h1 = heights(y1[0], sole, patches, consts)
    kept = ca.logic_or(sole[0] == 0, ca.mmin(h1 == h0))
    p2 = ca.vertcat(p[:n_p - len(SOLE_PHASES)], h1)
    again = ca.Function("second_pass", args, [out(a2.solver(
        x0=y[:nx], lam_x0=y[nx:2 * nx], lam_g0=y[2 * nx:], p=p, lbx=lbx, ubx=ubx, lbg=lbg,
        ubg=ubg))])
    y2 = ca.Function.if_else(f"second_pass_{a2.stance.value}", keep, again)(
        kept, y1, p2, *bounds)
    chosen_p = ca.if_else(kept, p, p2)
    chosen_h = ca.if_else(kept, h0, h1)
    return ca.Function(f"retry_{a2.stance.value}",
                       [y, p, *bounds, sole, patches, consts, h0],
                       [ca.vertcat(y2, chosen_p, chosen_h)])
