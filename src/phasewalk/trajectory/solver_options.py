"""Solver options of the Algorithm 2 NLP (:mod:`phasewalk.trajectory.algorithm2_nlp`).

:func:`default_options` are the quiet defaults of a plugin; :func:`replan_ipopt_options` are
IPOPT's for a re-plan's solves started at the old solution.
"""

from __future__ import annotations

from typing import Any

__all__ = ["default_options", "replan_ipopt_options"]


def default_options(solver: str) -> dict[str, Any]:
    """Quiet options for IPOPT (and an exact-Hessian SQP with qrqp for ``sqpmethod``)."""
    if solver == "ipopt":
        return {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                "ipopt.tol": 1e-12, "ipopt.acceptable_tol": 1e-10,
                "ipopt.bound_relax_factor": 0.0}
    if solver == "sqpmethod":
        # error_on_fail False: a QP qrqp cannot finish (measured on a drop's swing) lets the
        # SQP go on from its iterate instead of raising; success is still the SQP's own
        return {"qpsol": "qrqp", "print_time": False, "print_header": False,
                "print_iteration": False, "print_status": False, "qpsol_options": {"print_iter": False,
                                                            "print_header": False,
                                                            "error_on_fail": False}}
    return {"print_time": False}


def replan_ipopt_options() -> dict[str, Any]:
    """IPOPT options for a re-plan's Algorithm 2 solves started at the old solution: the
    defaults with the adaptive barrier update (the default monotone update starts at
    μ = 0.1, far from a start that is nearly optimal), its probing (Mehrotra) oracle and
    IPOPT's warm start of the primal point (``warm_start_init_point``: the start moved into
    the bounds' interior by 1e-5 only, the bound multipliers started at 1e-5, instead of
    the default push of 1e-2 and unit multipliers; with it the adaptive update's first μ
    comes from the oracle: μ₀ = 1e-1 and 1e-5 gave the same iterations on five pushes'
    solves of the re-planned step and the next);
    and MUMPS without its permuting scaling (``mumps_permuting_scaling`` 0: the weighted
    matching it computes for every factorization of the 92-row KKT system was ~0.4 ms of a
    2.5 ms solve; the same iterations, iterates within 9e-13 on the bench's 80 solves).

    Measured on the re-plan bench's 32 solves of the re-planned step and the next
    (session 7, compiled callbacks, thread CPU): 9.5 and 8 iterations (median; 18 at most)
    against 13.5 and 8 with the adaptive update from 1e-4 and its quality-function oracle
    (whose section search was ~60 % of IPOPT's time per iteration) and 29.5 and 21 with the
    defaults; both solves 4.9–5.3 ms with the permuting scaling against 6.5–7.0 ms with the
    options before, 4.4–4.5 ms without it (at load 1–7); the rest of the horizon's 48 solves
    13 against 14.5 iterations. Every solution passes the KKT certificate of a generated
    solver (stationarity 1e-8); touchdown velocities within 7.3e-9 m/s of the default's, the
    free swing heights within 2e-4 m (their cost weight is ``SHAPE_WEIGHT`` = 1e-6: a height
    moved by 2e-4 m changes the cost by ~4e-14, below IPOPT's ``tol`` of 1e-12, so either
    solution is an optimum to that tolerance). ``tests/test_chain.py`` checks both against
    the KKT certificate and each other.
    """
    return {**default_options("ipopt"), "ipopt.mu_strategy": "adaptive",
            "ipopt.mu_oracle": "probing", "ipopt.mu_init": 1e-4,
            "ipopt.warm_start_init_point": "yes", "ipopt.warm_start_bound_push": 1e-5,
            "ipopt.warm_start_mult_bound_push": 1e-5, "ipopt.mumps_permuting_scaling": 0}
