"""Issue 20's solver choice, measured: the condensed 9-variable tick QP solved by CasADi's conic
plugins (``qrqp`` with its options, ``daqp``, ``osqp``) and by the tick's own Goldfarb-Idnani
solver (``pw_qp``, through the generated one-call tick), against ProxSuite at eps_abs 1e-12.

The states are every 10th tick of the ``enforced`` flat walk's first 0.5 s from 2 cm /
0.05 m/s initial errors (50 states; the sole's rows bind on every tick), each QP built by
``CondensedQP``'s data Function under both contact models. Prints, per solver, how many QPs it
solved and its largest deviation from ProxSuite's solution (the 9 output accelerations a; for
``pw_qp`` the 24 variables x = x0 + N a it returns). Needs a C compiler (the generated tick).

Usage: ``python scripts/compare_tick_qp.py``
"""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np

from phasewalk.bundled import bundled_problem
from phasewalk.control.tick import CondensedQP, OneCallTick
from phasewalk.model import load_biped
from phasewalk.problem import ContactModel, InitialError, Stance, load_problem
from phasewalk.tickgen import generated_ticks, record_states

_QUIET = {"print_iter": False, "print_header": False, "print_info": False,
          "error_on_fail": False}


def _conics(n_in: int) -> dict[str, ca.Function]:
    h, a = ca.Sparsity.dense(9, 9), ca.Sparsity.dense(n_in, 9)
    qp = {"h": h, "a": a}
    return {
        "qrqp (defaults)": ca.conic("q", "qrqp", qp, _QUIET),
        "qrqp max_iter 5000, tolerances 1e-6": ca.conic(
            "q", "qrqp", qp, {**_QUIET, "max_iter": 5000, "constr_viol_tol": 1e-6,
                              "dual_inf_tol": 1e-6}),
        "qrqp min_lam 1e-9": ca.conic("q", "qrqp", qp, {**_QUIET, "min_lam": 1e-9}),
        "daqp": ca.conic("q", "daqp", qp, {"error_on_fail": False}),
        "osqp (eps 1e-10, polished)": ca.conic(
            "q", "osqp", qp, {"error_on_fail": False,
                              "osqp": {"verbose": False, "eps_abs": 1e-10, "eps_rel": 1e-10,
                                       "max_iter": 100000, "polish": True}}),
    }


def main() -> None:
    """Run the comparison and print one line per solver and contact model."""
    problem = load_problem(bundled_problem("flat_terrain.toml"))
    biped = load_biped(problem.urdf_path())
    record = problem.replace(
        control=dataclasses.replace(problem.control, contact_model=ContactModel.ENFORCED),
        initial_error=InitialError((-0.02, -0.02, -0.02), (-0.05, -0.05, -0.05)))
    states = record_states(record, biped, 0.5)
    picked = range(0, len(states), 10)
    for model in ContactModel:
        control = dataclasses.replace(problem.control, contact_model=model)
        reference = {s: CondensedQP(biped, control, s, eps=1e-12, max_iter=10000)
                     for s in Stance}
        ticks = generated_ticks(biped, control)
        own = {s: OneCallTick(biped, control, s, ticks[s]) for s in Stance}
        conics = _conics(len(reference[Stance.LEFT].row_groups))
        solved = dict.fromkeys([*conics, "pw_qp"], 0)
        worst = dict.fromkeys([*conics, "pw_qp"], 0.0)
        failures: dict[str, set[str]] = {k: set() for k in solved}
        for i in picked:
            stance = Stance.LEFT if states.stance[i] == 0 else Stance.RIGHT
            args = (states.q[i], states.v[i], states.p[i], states.dp[i], states.ddp[i])
            qp = reference[stance]
            qp.set_support(states.support[i])
            ref = qp.solve(*args)
            a_ref = np.array(qp.qp.results.x)
            out = qp._out  # noqa: SLF001 - the QP data of this state
            lower = np.where(np.isfinite(out["l"]), out["l"], -1e20)
            upper = np.where(np.isfinite(out["u"]), out["u"], 1e20)
            for name, solver in conics.items():
                r = solver(h=out["H"], g=out["g"], a=out["Ct"].T, lba=lower, uba=upper,
                           lbx=-1e20, ubx=1e20)
                stats = solver.stats()
                if stats.get("success", False):
                    solved[name] += 1
                    worst[name] = max(worst[name],
                                      float(np.abs(np.array(r["x"]).ravel() - a_ref).max()))
                else:
                    failures[name].add(str(stats.get("return_status", "?")))
            tick = own[stance]
            tick.set_support(states.support[i])
            solved["pw_qp"] += 1  # raises ControlError if not solved
            worst["pw_qp"] = max(worst["pw_qp"],
                                 float(np.abs(tick.solve(*args).x - ref.x).max()))
        print(f"{model.value} ({len(reference[Stance.LEFT].row_groups)} inequality rows, "
              f"{len(picked)} states)")
        for name in solved:
            why = f"; failed: {', '.join(sorted(failures[name]))}" if failures[name] else ""
            print(f"  {name:38s} solved {solved[name]:3d}/{len(picked)}, largest deviation "
                  f"from ProxSuite {worst[name]:.2e}{why}")


if __name__ == "__main__":
    main()
