"""IPOPT over generated, compiled callbacks (the IPOPT counterpart of generated solvers).

IPOPT cannot be code-generated, but the Functions it calls can: the NLP (f, g), its reverse
derivative (IPOPT's multipliers use it; ``casadi.external`` finds it as ``adj1_<name>``) and
the gradient, Jacobian and Hessian Functions of the symbolic IPOPT solver are generated into
one cached library (:func:`phasewalk.codegen_library.cached_library`) and the solver is
``nlpsol("ipopt")`` over the loaded twins (options ``grad_f``, ``jac_g``, ``hess_lag``).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import casadi as ca

from phasewalk.codegen_library import GeneratedLibrary, cached_library

if TYPE_CHECKING:
    from phasewalk.model import Biped
    from phasewalk.problem import Stance

__all__ = ["compiled_ipopt_algorithm2"]


def _renamed(f: ca.Function, name: str) -> ca.Function:
    """An SX Function under another name (its C entry point)."""
    return ca.Function(name, f.sx_in(), f.call(f.sx_in()), f.name_in(), f.name_out())


def _ipopt_callbacks(problem: Mapping[str, Any], symbolic: ca.Function, name: str
                     ) -> list[ca.Function]:
    """The Functions IPOPT calls for an NLP, as code-generatable SX Functions named
    ``<name>_nlp`` (f, g), ``adj1_<name>_nlp`` (its reverse derivative, which
    ``casadi.external`` finds by that name; IPOPT's multipliers use it) and
    ``<name>_nlp_grad_f``, ``<name>_nlp_jac_g``, ``<name>_nlp_hess_l`` (taken from the
    symbolic IPOPT solver ``symbolic``: the same expressions and sparsity)."""
    nlp = ca.Function(f"{name}_nlp", [problem["x"], problem["p"]],
                      [problem["f"], problem["g"]], ["x", "p"], ["f", "g"])
    return [nlp, _renamed(nlp.reverse(1), f"adj1_{nlp.name()}"),
            *(_renamed(symbolic.get_function(n), f"{name}_{n}")
              for n in ("nlp_grad_f", "nlp_jac_g", "nlp_hess_l"))]


def _ipopt_over(lib: GeneratedLibrary, name: str, solver_name: str,
                options: Mapping[str, Any]) -> ca.Function:
    """``nlpsol(solver_name, "ipopt")`` over the twins of :func:`_ipopt_callbacks`."""
    def twin(n: str) -> ca.Function:
        return lib.load(f"{name}_{n}")

    return ca.nlpsol(solver_name, "ipopt", twin("nlp"),
                     {**options, "grad_f": twin("nlp_grad_f"), "jac_g": twin("nlp_jac_g"),
                      "hess_lag": twin("nlp_hess_l")})


def compiled_ipopt_algorithm2(biped: Biped, options: Mapping[str, Any] | None = None
                              ) -> dict[Stance, Any]:
    """Algorithm 2 per stance solved by IPOPT over generated, compiled callbacks.

    The NLP (f, g), its reverse derivative and the derivative Functions IPOPT calls are
    generated into one cached library (:func:`cached_library`, :func:`_ipopt_callbacks`) and
    the solver is ``nlpsol("ipopt")`` over the loaded twins (options ``grad_f``, ``jac_g``,
    ``hess_lag``). With Algorithm 2's default IPOPT options the iterates are those of the
    symbolic solver (measured: the same x to 0 on the re-plan bench's 30 solves, the same
    25.5 iterations, 5.7 against 9.1 ms per solve: the SX virtual machine's evaluations were
    3.7 ms of it).

    Args:
        biped: The robot.
        options: IPOPT options of the solvers (they live on the solver Function, i.e. on the
            returned objects); None for Algorithm 2's defaults, e.g.
            :func:`~phasewalk.trajectory.solver_options.replan_ipopt_options` for a re-plan.

    Returns:
        Per stance an :class:`~phasewalk.trajectory.Algorithm2` whose solver is the compiled
        IPOPT solver (reporting IPOPT's statistics, so no KKT certificate is needed).

    Raises:
        CodegenError: If there is no C compiler or generating or compiling fails.
    """
    import dataclasses

    from phasewalk.problem import Stance
    from phasewalk.trajectory import algorithm2, default_options

    base = {s: algorithm2(biped, s) for s in Stance}
    names = {s: f"algorithm2_ipopt_{s.value}" for s in Stance}
    lib = cached_library([f for s, a in base.items()
                          for f in _ipopt_callbacks(a.problem, a.solver, names[s])],
                         "phasewalk_algorithm2_ipopt")
    opts = default_options("ipopt") if options is None else dict(options)
    return {s: dataclasses.replace(a, solver=_ipopt_over(lib, names[s], a.solver.name(), opts))
            for s, a in base.items()}
