"""KKT certificates of NLP solutions, for solvers that report no statistics.

Generated (``casadi.external``) NLP solvers return their last iterate whatever happened, so the
planner, the trajectory generator and the code generator accept a point only when it satisfies
the Karush-Kuhn-Tucker conditions of the problem within tolerance.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import casadi as ca
import numpy as np

from phasewalk.buffered import BufferedFunction

__all__ = ["certify", "nlp_certificate"]


def nlp_certificate(problem: Mapping[str, ca.SX], name: str) -> ca.Function:
    r"""The KKT residuals of an ``nlpsol`` problem dict at a point, as one Function.

    CasADi's Lagrangian is L = f + λ_gᵀ g + λ_xᵀ x; a KKT point has ∇_x L = 0, bounds met, and
    each multiplier's sign pointing at an active bound (λ > 0 at an upper, λ < 0 at a lower).

    Args:
        problem: {x, p, f, g} (SX).
        name: Name of the Function.

    Returns:
        Function ``name``: inputs ``x, p, lam_x, lam_g, lbx, ubx, lbg, ubg``; outputs
        ``primal`` (largest bound violation), ``stationarity`` (‖∇_x L‖_∞) and
        ``complementarity`` (largest min(|λ_i|, distance to the bound λ_i points at)).
    """
    x, f = problem["x"], problem["f"]
    p = problem.get("p", ca.SX.sym("p", 0))
    g = problem.get("g", ca.SX.zeros(0, 1))
    nx, ng = x.numel(), g.numel()
    lam_x, lam_g = ca.SX.sym("lam_x", nx), ca.SX.sym("lam_g", ng)
    lbx, ubx = ca.SX.sym("lbx", nx), ca.SX.sym("ubx", nx)
    lbg, ubg = ca.SX.sym("lbg", ng), ca.SX.sym("ubg", ng)
    grad = ca.gradient(f + ca.dot(lam_g, g) + ca.dot(lam_x, x), x)

    def worst(v: ca.SX) -> ca.SX:
        return ca.mmax(ca.vertcat(0, v))

    primal = worst(ca.vertcat(lbx - x, x - ubx, lbg - g, g - ubg))
    comp = worst(ca.vertcat(ca.fmin(ca.fmax(lam_x, 0), ubx - x),
                            ca.fmin(ca.fmax(-lam_x, 0), x - lbx),
                            ca.fmin(ca.fmax(lam_g, 0), ubg - g),
                            ca.fmin(ca.fmax(-lam_g, 0), g - lbg)))
    return ca.Function(name, [x, p, lam_x, lam_g, lbx, ubx, lbg, ubg],
                       [primal, ca.norm_inf(grad), comp],
                       ["x", "p", "lam_x", "lam_g", "lbx", "ubx", "lbg", "ubg"],
                       ["primal", "stationarity", "complementarity"])


def certify(certificate: ca.Function | BufferedFunction, out: Mapping[str, Any],
            args: Mapping[str, Any],
            primal_tol: float = 1e-8, dual_tol: float = 1e-6,
            complementarity_tol: float | None = None) -> tuple[bool, str]:
    """Check a solver output against the KKT conditions (for solvers without statistics).

    Args:
        certificate: From :func:`nlp_certificate` for the solver's problem (or its
            :class:`~phasewalk.buffered.BufferedFunction`).
        out: The solver's outputs (``x``, ``lam_x``, ``lam_g``).
        args: The solver's inputs (``p`` and all four bounds).
        primal_tol: Allowed bound violation [units of x and g].
        dual_tol: Allowed stationarity residual [units of ∇f].
        complementarity_tol: Allowed complementarity residual; None for ``dual_tol``.

    Returns:
        Whether the point is a KKT point within tolerance, and a status string naming the
        three residuals.
    """
    primal, dual, comp = (float(np.asarray(v).ravel()[0]) for v in certificate(
        out["x"], args["p"], out["lam_x"], out["lam_g"], args["lbx"], args["ubx"],
        args["lbg"], args["ubg"]))
    comp_tol = dual_tol if complementarity_tol is None else complementarity_tol
    ok = bool(primal <= primal_tol and dual <= dual_tol and comp <= comp_tol)
    status = (f"{'KKT_certified' if ok else 'KKT_violated'} (primal {primal:.1e}, "
              f"stationarity {dual:.1e}, complementarity {comp:.1e})")
    return ok, status
