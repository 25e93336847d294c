"""Bench rows of the chained re-plan paths (trajectory.chain, chain_ipopt) and of IPOPT over
compiled callbacks (codegen_ipopt), each beside the step-by-step path measured in the same run
(:func:`phasewalk.bench.replan.suite` calls them with its samples)."""

from __future__ import annotations

import logging
from collections.abc import Callable

from phasewalk.bench.core import Row, Timing
from phasewalk.model import Biped
from phasewalk.problem import Stance
from phasewalk.sim.replan_record import Solvers
from phasewalk.trajectory.algorithm2_solver import Algorithm2
from phasewalk.trajectory.chain import ChainedAlgorithm2, chained_algorithm2
from phasewalk.trajectory.chain_ipopt import ipopt_chained
from phasewalk.trajectory.solver_options import replan_ipopt_options

__all__ = ["chained_rows", "generated_chains", "ipopt_rows"]

_LOG = logging.getLogger(__name__)
Samples = Callable[..., dict[str, list[float]]]
"""``samples(solvers, a2_solver=..., adoption=...)``: the re-plan bench's wall and thread CPU
times of detection → first references (``first``, ``first_cpu``) and of the rest of the
horizon (``rest``, ``rest_cpu``) [s]."""


def _total(d: dict[str, list[float]], cpu: str = "") -> Timing:
    return Timing.of([a + b for a, b in zip(d["first" + cpu], d["rest" + cpu], strict=True)])


def generated_chains(biped: Biped) -> ChainedAlgorithm2 | None:
    """The generated Algorithm 2 chains (None, logged, without a C compiler)."""
    from phasewalk.codegen import compiled_or_fallback

    return compiled_or_fallback(lambda: chained_algorithm2(biped), required=False,
                                what="the generated Algorithm 2 chains",
                                fallback="no chained rows", log=_LOG)


def _compiled_ipopt(biped: Biped, options: dict[str, object] | None = None
                    ) -> dict[Stance, Algorithm2] | None:
    """IPOPT over compiled callbacks with ``options`` (None, logged, without a C compiler)."""
    from phasewalk.codegen import compiled_ipopt_algorithm2, compiled_or_fallback

    return compiled_or_fallback(lambda: compiled_ipopt_algorithm2(biped, options),
                                required=False, what="IPOPT over compiled callbacks",
                                fallback="no compiled-IPOPT rows", log=_LOG)


def chained_rows(biped: Biped, gen: Solvers, samples: Samples, g: dict[str, list[float]],
                 ga: dict[str, list[float]], horizon: int) -> list[Row]:
    """The generated chains' rows beside the generated step-by-step samples ``g`` (and
    ``ga`` with the adoption check) of the same run."""
    chained = generated_chains(biped)
    if chained is None:
        return []
    both = "median <= 2 ms, p99 <= 5 ms"
    c = samples(gen, a2_solver=chained)
    first = ("detection -> references of the re-planned step and the next, generated chain "
             "(NLP + plan + Algorithm 2 x 2 in one generated call)")
    ca_ = samples(gen, adoption=True, a2_solver=chained)
    return [
        Row(first + ", wall", Timing.of(c["first"]), "generated step by step, wall",
            Timing.of(g["first"]), both, 2e-3, 5e-3),
        Row(first + ", thread CPU", Timing.of(c["first_cpu"]),
            "generated step by step, thread CPU", Timing.of(g["first_cpu"]), both, 2e-3, 5e-3),
        Row("detection -> references of the whole horizon (5 steps), generated chain (calls "
            "of <= 3 steps), thread CPU", _total(c, "_cpu"),
            "generated step by step, thread CPU", _total(g, "_cpu"), "<= 10 ms", 10e-3),
        Row("detection -> references of the whole horizon, generated chain, wall", _total(c),
            "generated step by step, wall", _total(g), "<= 10 ms", 10e-3),
        Row(f"detection -> first references with the adoption check (NLP + plan + Algorithm 2 "
            f"x {horizon + 3} + 4 predictions), generated chain, thread CPU",
            Timing.of(ca_["first_cpu"]), "generated step by step, thread CPU",
            Timing.of(ga["first_cpu"])),
    ]


def ipopt_rows(biped: Biped, ipopt: Solvers, samples: Samples, ip: dict[str, list[float]]
               ) -> list[Row]:
    """IPOPT over compiled callbacks (default options, the re-plan options, and those on the
    chained path) beside the symbolic IPOPT samples ``ip`` of the same run."""
    compiled = _compiled_ipopt(biped)
    if compiled is None:
        return []
    target = ("<= 10 ms", 10e-3)
    ci = samples(ipopt, a2_solver=compiled)
    what = ("detection -> references of the re-planned step and the next, IPOPT over "
            "compiled callbacks (Algorithm 2's f, g, gradient, Jacobian, Hessian generated)")
    rows = [Row(what + ", thread CPU", Timing.of(ci["first_cpu"]),
                "IPOPT (SX virtual machine), thread CPU", Timing.of(ip["first_cpu"]), *target),
            Row(what + ", wall", Timing.of(ci["first"]), "IPOPT, wall", Timing.of(ip["first"]),
                *target),
            Row("detection -> references of the whole horizon, IPOPT over compiled callbacks, "
                "thread CPU", _total(ci, "_cpu"), "IPOPT, thread CPU", _total(ip, "_cpu"),
                *target)]
    warm = _compiled_ipopt(biped, replan_ipopt_options())
    if warm is None:
        return rows
    cw = samples(ipopt, a2_solver=warm)
    what = ("detection -> references of the re-planned step and the next, IPOPT over "
            "compiled callbacks with the re-plan options (adaptive barrier, probing oracle, "
            "primal warm start, MUMPS without permuting scaling)")
    rows += [Row(what + ", thread CPU", Timing.of(cw["first_cpu"]),
                 "IPOPT (SX virtual machine, default options), thread CPU",
                 Timing.of(ip["first_cpu"]), *target),
             Row(what + ", wall", Timing.of(cw["first"]), "IPOPT, wall", Timing.of(ip["first"]),
                 *target),
             Row("detection -> references of the whole horizon, IPOPT over compiled callbacks "
                 "with the re-plan options, thread CPU", _total(cw, "_cpu"),
                 "IPOPT, thread CPU", _total(ip, "_cpu"), *target)]
    cl = samples(ipopt, a2_solver=ipopt_chained(biped, warm))
    what = ("detection -> references of the re-planned step and the next, IPOPT over "
            "compiled callbacks with the re-plan options, chained path (chain_ipopt)")
    rows += [Row(what + ", thread CPU", Timing.of(cl["first_cpu"]),
                 "the same solvers step by step, thread CPU", Timing.of(cw["first_cpu"]),
                 *target),
             Row(what + ", wall", Timing.of(cl["first"]), "step by step, wall",
                 Timing.of(cw["first"]), *target)]
    return rows
