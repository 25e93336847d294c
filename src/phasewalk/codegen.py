"""C code generation of phasewalk's symbolic layers (design.md, "Outputs").

Every layer is a ``casadi.Function``; this module writes a set of them as one C source and
header (``casadi.CodeGenerator``), compiles them with the system C compiler
(``-O3 -fPIC -shared``) into a shared library, loads them back with ``casadi.external`` as drop-in
twins, and writes a standalone C program plus Makefile that calls one generated Function (the
Algorithm 2 solver of the problem's first step) with fixed inputs and prints its outputs —
buildable and runnable with no Python.

NLP solvers generate as self-contained C when they use ``sqpmethod`` with the ``qrqp`` QP solver
(no IPOPT or other third-party library is linked). A generated solver reports no statistics
(``stats()`` is empty, and it returns its last iterate even when it fails), so its solutions are
accepted through a KKT certificate (:func:`nlp_certificate`, :func:`certify`): primal bound
violation and the Lagrangian's gradient at the returned point and multipliers.

:func:`build` writes a problem's whole pipeline (:class:`Pipeline`: PIPM flow, keyframe map Φ,
Algorithm 2 per stance, the re-planning horizon NLP, the controller's QP data per stance) into
one library plus a standalone program that solves the problem's first Algorithm 2 step, into a
temporary folder beside the target that is renamed into place only when everything compiled.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import shutil
import subprocess
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import casadi as ca
import numpy as np

from phasewalk.exceptions import PhasewalkError
from phasewalk.kkt import certify, nlp_certificate

if TYPE_CHECKING:
    from phasewalk.model import Biped
    from phasewalk.problem import Problem, Stance

__all__ = [
    "MANIFEST",
    "QP_MAX_ITER",
    "QP_MIN_LAM",
    "Build",
    "CodegenError",
    "GeneratedLibrary",
    "Pipeline",
    "algorithm2_sqp_options",
    "build",
    "compiled_ipopt_algorithm2",
    "c_compiler",
    "cached_library",
    "certify",
    "compile_library",
    "compiled_or_fallback",
    "generate_library",
    "load_build",
    "nlp_certificate",
    "pipeline_functions",
    "write_standalone",
]

_LOG = logging.getLogger(__name__)
MANIFEST = "manifest.json"
"""Name of the file :func:`build` writes beside the library (problem, Functions, timings)."""


class CodegenError(PhasewalkError):
    """Generating, compiling or loading C code failed."""


def c_compiler() -> str | None:
    """The C compiler to use (``$CC``, else gcc, else cc), or None when there is none."""
    for cand in (os.environ.get("CC"), "gcc", "cc"):
        if cand and shutil.which(cand):
            return shutil.which(cand)
    return None


_T = TypeVar("_T")


def compiled_or_fallback(build: Callable[[], _T], *, required: bool, what: str, fallback: str,
                         log: logging.Logger) -> _T | None:
    """``build()`` (generated code, compiled), or None when it cannot be had and is optional.

    Args:
        build: Generates, compiles and loads the code (raises :class:`CodegenError`).
        required: Raise instead of falling back.
        what: What ``build`` makes, for the log (e.g. "the generated tick").
        fallback: What runs instead, for the log.
        log: The caller's logger.

    Returns:
        ``build()``, or None (logged at info without a C compiler, at warning when building
        fails) unless ``required``.

    Raises:
        CodegenError: If ``required`` and building fails.
    """
    if c_compiler() is None and not required:
        log.info("no C compiler: %s", fallback)
        return None
    try:
        return build()
    except CodegenError as e:
        if required:
            raise
        log.warning("%s is unavailable (%s): %s", what, e, fallback)
        return None


@dataclass(frozen=True, slots=True)
class GeneratedLibrary:
    """C sources of a set of Functions and, once compiled, their shared library.

    Attributes:
        name: Base name of the files (``<name>.c``, ``<name>.h``, ``lib<name>.so``).
        source: The C source file.
        header: The C header file.
        library: The compiled shared library, or None before compilation.
        functions: Names of the Functions it holds.
    """

    name: str
    source: Path
    header: Path
    library: Path | None
    functions: tuple[str, ...]

    def load(self, name: str) -> ca.Function:
        """The generated twin of one Function, loaded with ``casadi.external``.

        Raises:
            CodegenError: If the library is not compiled or lacks the Function.
        """
        if self.library is None:
            raise CodegenError(f"library {self.name!r}: not compiled yet")
        if name not in self.functions:
            raise CodegenError(f"library {self.name!r}: has no Function {name!r} "
                               f"(it has {', '.join(self.functions)})")
        return ca.external(name, str(self.library))

    def load_all(self) -> dict[str, ca.Function]:
        """Every Function of the library, by name."""
        return {n: self.load(n) for n in self.functions}


def generate_library(functions: Sequence[ca.Function], out_dir: str | os.PathLike[str],
                     name: str = "phasewalk_gen") -> GeneratedLibrary:
    """Write C source and header for ``functions`` into ``out_dir``.

    Args:
        functions: The Functions; their names become the C entry points.
        out_dir: Target folder (created if needed).
        name: Base name of the files.

    Raises:
        CodegenError: If two Functions share a name or CasADi cannot generate one.
    """
    names = [f.name() for f in functions]
    if len(set(names)) != len(names):
        raise CodegenError(f"functions: duplicate names in {names}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=out) as tmp:
        try:
            cg = ca.CodeGenerator(f"{name}.c", {"with_header": True})
            for f in functions:
                cg.add(f)
            cg.generate(str(tmp) + os.sep)  # the prefix is the folder: no chdir
        except RuntimeError as e:
            raise CodegenError(f"casadi could not generate {name!r}: {e}") from None
        for ext in (".c", ".h"):
            os.replace(Path(tmp) / f"{name}{ext}", out / f"{name}{ext}")
    return GeneratedLibrary(name, out / f"{name}.c", out / f"{name}.h", None, tuple(names))


def compile_library(lib: GeneratedLibrary, flags: Sequence[str] = ("-O3",)) -> GeneratedLibrary:
    """Compile a generated library into ``lib<name>.so`` beside its source.

    Raises:
        CodegenError: If no C compiler is found or compilation fails.
    """
    cc = c_compiler()
    if cc is None:
        raise CodegenError("no C compiler found (set CC, or install gcc)")
    target = lib.source.parent / f"lib{lib.name}.so"
    tmp = target.with_suffix(".so.tmp")
    cmd = [cc, *flags, "-fPIC", "-shared", str(lib.source), "-o", str(tmp), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        tmp.unlink(missing_ok=True)
        first = (proc.stderr.strip().splitlines() or ["(no output)"])[0]
        raise CodegenError(f"compiling {lib.source.name} failed: {first}")
    os.replace(tmp, target)
    return GeneratedLibrary(lib.name, lib.source, lib.header, target, lib.functions)


def _cache_root() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "phasewalk" / "codegen"


def cached_library(functions: list[ca.Function], name: str) -> GeneratedLibrary:
    """Generate ``functions``; compile at -O3 unless the same source is already cached (in
    ``$XDG_CACHE_HOME/phasewalk/codegen/<name>-<digest of the source>``).

    Args:
        functions: The Functions.
        name: Base name of the library.

    Raises:
        CodegenError: If generation or compilation fails.
    """
    with tempfile.TemporaryDirectory() as tmp:
        lib = generate_library(functions, tmp, name)
        digest = hashlib.sha256(lib.source.read_bytes()).hexdigest()[:16]
        folder = _cache_root() / f"{name}-{digest}"
        so = folder / f"lib{name}.so"
        if not so.exists():
            lib = compile_library(lib)
            folder.parent.mkdir(parents=True, exist_ok=True)
            staging = Path(tempfile.mkdtemp(dir=folder.parent, prefix=f".{folder.name}."))
            for path in (lib.source, lib.header, lib.library):
                shutil.copy2(path, staging / path.name)
            try:
                os.replace(staging, folder)
            except OSError:  # another run cached it first
                shutil.rmtree(staging, ignore_errors=True)
    return GeneratedLibrary(name, folder / f"{name}.c", folder / f"{name}.h", so,
                            tuple(f.name() for f in functions))


def _c_number(v: float) -> str:
    if np.isposinf(v):
        return "INFINITY"
    if np.isneginf(v):
        return "-INFINITY"
    return repr(float(v))


def _c_string(text: str) -> str:
    """A C string literal of ``text`` (UTF-8 bytes outside ASCII as octal escapes)."""
    out = []
    for b in text.encode("utf-8"):
        ch = chr(b)
        if ch in '"\\':
            out.append("\\" + ch)
        elif ch == "%":
            out.append("%%")
        elif 32 <= b < 127:
            out.append(ch)
        else:
            out.append(f"\\{b:03o}")
    return '"' + "".join(out) + '"'


def _c_array(values: np.ndarray) -> str:
    vals = np.asarray(values, dtype=float).ravel(order="F")
    return "{" + ", ".join(_c_number(v) for v in vals) + "}" if vals.size else "{0}"


def _call_block(fn: ca.Function, args: Sequence[str], results: Sequence[str], tag: str) -> str:
    """C statements that call a generated Function; ``flag_<tag>`` holds its return value."""
    name = fn.name()
    return f"""  {{
    const casadi_real* arg[{name}_SZ_ARG];
    casadi_real* res[{name}_SZ_RES];
    casadi_int sz_arg, sz_res, sz_iw, sz_w;
    {name}_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
    casadi_int* iw = (casadi_int*)malloc(sizeof(casadi_int) * (sz_iw > 0 ? sz_iw : 1));
    casadi_real* w = (casadi_real*)malloc(sizeof(casadi_real) * (sz_w > 0 ? sz_w : 1));
    const casadi_real* ins[] = {{{", ".join(args) or "0"}}};
    for (int i = 0; i < {fn.n_in()}; ++i) arg[i] = ins[i];
    casadi_real* outs[] = {{{", ".join(results) or "0"}}};
    for (int i = 0; i < {fn.n_out()}; ++i) res[i] = outs[i];
    {name}_incref();
    int mem = {name}_checkout();
    flag_{tag} = {name}(arg, res, iw, w, mem);
    {name}_release(mem);
    {name}_decref();
    free(iw);
    free(w);
  }}"""


def write_standalone(lib: GeneratedLibrary, function: ca.Function,
                     inputs: Mapping[str, np.ndarray], out_dir: str | os.PathLike[str],
                     program: str = "solve_step", *, title: str = "",
                     labels: Mapping[str, str] | None = None,
                     certificate: ca.Function | None = None,
                     tolerances: tuple[float, float, float] = (1e-8, 1e-6, 1e-6)) -> Path:
    """Write a C program and Makefile that call one generated Function and print its outputs.

    The program links the generated source statically; ``make`` builds it and ``make run`` runs
    it. It prints ``title``, then each output as a label line ``# name: label`` followed by
    ``name = v0 v1 ...`` (17 significant digits). With a ``certificate``
    (:func:`~phasewalk.kkt.nlp_certificate` of an NLP solver's problem, generated into the same
    library) it then prints ``status: KKT_certified (...)`` or ``status: KKT_violated (...)``
    with the three residuals against ``tolerances`` and exits with status 2 when violated (a
    generated solver returns its last iterate whether or not it converged).

    Args:
        lib: The generated (not necessarily compiled) library holding ``function``.
        function: The Function to call (its name is the C entry point).
        inputs: Numeric values of its inputs by name (missing inputs take the Function's
            defaults, e.g. ±inf bounds of an NLP solver).
        out_dir: Folder for ``<program>.c`` and ``Makefile``.
        program: Name of the executable.
        title: First line the program prints (what it solves).
        labels: What each output is, with units, by output name.
        certificate: KKT residual Function of ``function``'s NLP (inputs ``x, p, lam_x,
            lam_g, lbx, ubx, lbg, ubg``), or None.
        tolerances: Allowed primal violation, stationarity and complementarity residuals.

    Returns:
        The Makefile's path.
    """
    fname = function.name()
    if fname not in lib.functions:
        raise CodegenError(f"library {lib.name!r}: has no Function {fname!r}")
    unknown = set(inputs) - set(function.name_in())
    if unknown:
        raise CodegenError(f"inputs: {sorted(unknown)} are not inputs of {fname!r} "
                           f"({', '.join(function.name_in())})")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    decl, args = [], []
    for i, n in enumerate(function.name_in()):
        sp = function.sparsity_in(i)
        if n in inputs:
            given = np.asarray(inputs[n], dtype=float)
            dense = np.broadcast_to(given.reshape(-1, 1) if given.ndim <= 1 else given, sp.shape)
        else:
            dense = np.full(sp.shape, function.default_in(i))
        nz = np.asarray(ca.DM(dense)[sp]).ravel() if sp.nnz() else np.zeros(0)
        decl.append(f"  static const casadi_real in_{i}[] = {_c_array(nz)};")
        args.append(f"in_{i}")
    labels = labels or {}
    res_decl, res_print = [], []
    for i, n in enumerate(function.name_out()):
        nnz = max(function.sparsity_out(i).nnz(), 1)
        res_decl.append(f"  static casadi_real out_{i}[{nnz}];")
        label = _c_string(f"# {n}: {labels[n]}") + '"\\n"' if n in labels else None
        res_print.append(
            (f"  printf({label});\n" if label else "")
            + f'  printf("{n} =");\n  for (int k = 0; k < {function.sparsity_out(i).nnz()}; ++k) '
            f'printf(" %.17g", out_{i}[k]);\n  printf("\\n");')
    check = ""
    if certificate is not None:
        if certificate.name() not in lib.functions:
            raise CodegenError(f"library {lib.name!r}: has no Function {certificate.name()!r}")
        by_name = {n: f"in_{i}" for i, n in enumerate(function.name_in())}
        by_name |= {n: f"out_{i}" for i, n in enumerate(function.name_out())}
        try:
            cargs = [by_name[n] for n in certificate.name_in()]
        except KeyError as e:
            raise CodegenError(f"certificate {certificate.name()!r}: input {e} is neither an "
                               f"input nor an output of {fname!r}") from None
        tp, td, tc = tolerances
        check = f"""  static casadi_real kkt[3];
  int flag_kkt = 0;
{_call_block(certificate, cargs, ["kkt", "kkt + 1", "kkt + 2"], "kkt")}
  int certified = !flag_kkt && kkt[0] <= {tp!r} && kkt[1] <= {td!r} && kkt[2] <= {tc!r};
  printf("status: %s (primal %.1e <= {tp:g}, stationarity %.1e <= {td:g}, "
         "complementarity %.1e <= {tc:g})\\n", certified ? "KKT_certified" : "KKT_violated",
         kkt[0], kkt[1], kkt[2]);
  if (!certified) return 2;"""
    heading = f"  printf({_c_string(title)}" + ' "\\n");' if title else ""
    src = f"""/* Generated by phasewalk: calls {fname} from {lib.source.name} and prints its outputs. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include "{lib.header.name}"

int main(void) {{
{chr(10).join(decl)}
{chr(10).join(res_decl)}
  int flag_main = 0;
{_call_block(function, args, [f"out_{i}" for i in range(function.n_out())], "main")}
  if (flag_main) {{
    fprintf(stderr, "{fname} returned %d\\n", flag_main);
    return 1;
  }}
{heading}
{chr(10).join(res_print)}
{check}
  return 0;
}}
"""
    (out / f"{program}.c").write_text(src, encoding="utf-8")
    rel = os.path.relpath(lib.source, out)
    inc = os.path.relpath(lib.header.parent, out)
    makefile = out / "Makefile"
    makefile.write_text(
        f"# Builds {program} from the generated {lib.source.name}; no Python needed.\n"
        f"CC ?= gcc\nCFLAGS ?= -O3\n\n"
        f"{program}: {program}.c {rel}\n"
        f"\t$(CC) $(CFLAGS) -I{inc} -o $@ {program}.c {rel} -lm\n\n"
        f"run: {program}\n\t./{program}\n\n"
        f"clean:\n\trm -f {program}\n\n.PHONY: run clean\n",
        encoding="utf-8")
    return makefile


QP_MAX_ITER = 50
"""Active-set iterations of a generated SQP's ``qrqp`` sub-problem (Algorithm 2: 6 variables,
43 rows; the re-planning NLP: a few more); a sub-problem that needs more belongs to a solve
that is failing anyway (measured: the successful warm-started solves of the re-plan bench
need far fewer, and outcomes and solutions are unchanged)."""

QP_MIN_LAM = 1e-6
"""``qrqp``'s ``min_lam``: warm-start multipliers smaller than this in magnitude start the
sub-problem inactive. ``sqpmethod`` warm-starts each QP from the last one's multipliers, and
qrqp marks a constraint it keeps in its active set with a zero multiplier by a multiplier of
±DBL_MIN (2.2e-308); with the default 0 such a row (measured: three swing-reach rows at 0.3–0.6,
far from their bounds 0 and 1) starts the next QP enforced at its bound, and qrqp cycled
between enforcing and dropping it until ``QP_MAX_ITER`` and returned a zero step, so the SQP
stopped ("search direction becomes too small") at a stationarity of 2.5e-7 on
``uneven_terrain``'s step 3 (window over the lowest foothold) from the bench's start. Any
threshold above the placeholder drops them; larger ones also start rows with tiny multipliers
inactive, which qrqp re-enforces if they bind. Measured over 126 steps (the bundled plans,
verbatim and keyframe-optimized, and 12 rough terrains), solved from the bench's start
(naive touchdown), uncertified after the first solve / after ``Algorithm2.solve``'s restart:
0 → 20 / 15, 1e-300 → 5 / 2, 1e-12 → 5 / 0, 1e-9 → 3 / 0, 1e-6 → 1 / 0. The QP's solution,
hence the SQP's fixed points and the KKT check, are unchanged (it only seeds the active
set)."""


def algorithm2_sqp_options() -> dict[str, Any]:
    """``sqpmethod`` options of the generated Algorithm 2 solver.

    Exact Hessian of the Lagrangian, ``qrqp`` sub-problems, tight tolerances (IPOPT's run at
    ``tol`` 1e-12): from the naive touchdown x0 it reaches IPOPT's optimum in 1–5 iterations on
    every step of the bundled plans. Failures are not raised (generated code cannot): the
    caller certifies the solution (:func:`certify`). Each ``qrqp`` sub-problem stops after
    ``QP_MAX_ITER`` active-set iterations (qrqp's default 1000 let a stalling SQP spend
    100 ms per iteration, 2 s per failed solve, on hard re-planned swings) and drops the
    ±DBL_MIN placeholder multipliers of its warm start (``QP_MIN_LAM``).
    """
    return {"qpsol": "qrqp", "print_time": False, "print_header": False,
            "print_iteration": False, "print_status": False, "error_on_fail": False,
            "max_iter": 100, "tol_pr": 1e-12, "tol_du": 1e-10,
            "qpsol_options": {"print_iter": False, "print_header": False, "print_info": False,
                              "error_on_fail": False, "max_iter": QP_MAX_ITER,
                              "min_lam": QP_MIN_LAM}}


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
            :func:`~phasewalk.trajectory.algorithm2.replan_ipopt_options` for a re-plan.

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


@dataclass(frozen=True, slots=True)
class Pipeline:
    """The Functions of one problem's pipeline that :func:`build` generates.

    Each stands for the symbolic original, or (after :meth:`generated`) its compiled twin;
    the twins plug into the pipeline's hooks: ``algorithm2(..., solver=pipeline.algorithm2)``
    and ``generate(..., solver=pipeline.algorithm2)``, ``replan(..., solver=pipeline.replan)``,
    ``Controller(..., qp_data=pipeline.qp_data)``.

    Attributes:
        pipm_flow: ``pipm_flow`` (Eq. 4) for the problem's mass and g.
        keyframe_map: Φ (Eq. 9).
        algorithm2: The Algorithm 2 ``sqpmethod``/``qrqp`` solver per stance
            (``algorithm2_left``, ``algorithm2_right``).
        replan: The re-planning NLP solver (``sqpmethod``/``qrqp``) for the problem's horizon
            and strategy (``keyframe`` when re-planning is off).
        qp_data: The controller's QP data per stance (``qp_data_left``, ``qp_data_right``).
        replan_horizon: H of ``replan``.
    """

    pipm_flow: ca.Function
    keyframe_map: ca.Function
    algorithm2: Mapping[Stance, ca.Function]
    replan: ca.Function
    qp_data: Mapping[Stance, ca.Function]
    replan_horizon: int

    def functions(self) -> tuple[ca.Function, ...]:
        """Every Function, in generation order."""
        return (self.pipm_flow, self.keyframe_map, *self.algorithm2.values(), self.replan,
                *self.qp_data.values())

    def generated(self, lib: GeneratedLibrary) -> Pipeline:
        """The same pipeline with every Function swapped for its twin loaded from ``lib``.

        Raises:
            CodegenError: If ``lib`` is not compiled or lacks one of the Functions.
        """
        def twin(f: ca.Function) -> ca.Function:
            return lib.load(f.name())

        return Pipeline(twin(self.pipm_flow), twin(self.keyframe_map),
                        {s: twin(f) for s, f in self.algorithm2.items()}, twin(self.replan),
                        {s: twin(f) for s, f in self.qp_data.items()}, self.replan_horizon)


def pipeline_functions(problem: Problem, biped: Biped | None = None,
                       replan_horizon: int | None = None) -> Pipeline:
    """The symbolic Functions of a problem's pipeline (see :class:`Pipeline`).

    Args:
        problem: The problem (mass, g, re-planning, control settings).
        biped: The robot; None loads the problem's.
        replan_horizon: H of the re-planning solver; None for the problem's.
    """
    from phasewalk.control import ContactLimits, build_qp_data
    from phasewalk.model import load_biped
    from phasewalk.planner import keyframe_map, pipm_flow, replan_solver
    from phasewalk.problem import ContactModel, ReplanStrategy, Stance
    from phasewalk.trajectory import algorithm2

    robot = load_biped(problem.urdf_path()) if biped is None else biped
    r = problem.replanning
    strategy = (ReplanStrategy.KEYFRAME
                if r.strategy in (ReplanStrategy.NONE, ReplanStrategy.AUTO) else r.strategy)
    h = r.horizon if replan_horizon is None else replan_horizon
    contact = (ContactLimits.from_foot(robot.foot, problem.control.friction)
               if problem.control.contact_model is ContactModel.ENFORCED else None)
    opts = algorithm2_sqp_options()
    return Pipeline(
        pipm_flow(problem.planner.mass, problem.planner.gravity), keyframe_map(),
        {s: algorithm2(robot, s, "sqpmethod", opts).solver for s in Stance},
        replan_solver(h, strategy, problem.planner.gravity, "sqpmethod").solver,
        {s: build_qp_data(robot, s, robot.torque_limit, contact) for s in Stance}, h)


@dataclass(frozen=True, slots=True)
class Build:
    """What :func:`build` wrote.

    Attributes:
        directory: The output folder.
        library: The compiled pipeline library.
        pipeline: The symbolic originals (``pipeline.generated(library)`` gives the twins).
        makefile: The standalone program's Makefile (``make run`` prints the solution).
        first_step: Inputs of the standalone call: the problem's first Algorithm 2 step
            (``x0`` naive touchdown, ``p``, bounds).
        first_solver: Name of the solver the standalone program calls.
        generate_seconds: Time to write the C sources [s].
        compile_seconds: Time to compile the library [s].
    """

    directory: Path
    library: GeneratedLibrary
    pipeline: Pipeline = field(repr=False)
    makefile: Path
    first_step: Mapping[str, np.ndarray] = field(repr=False)
    first_solver: str
    generate_seconds: float
    compile_seconds: float


def _first_step(problem: Problem, biped: Biped) -> tuple[Stance, dict[str, np.ndarray]]:
    """The first Algorithm 2 step's solver inputs (parameters from the IPOPT nominal
    trajectory, x0 the naive touchdown: zero horizontal, minimum downward speed, swing
    control points 5 cm above the required height)."""
    from phasewalk.planner import plan
    from phasewalk.trajectory import PARAMETERS, Algorithm2, generate

    settings = problem.trajectory
    rec = generate(plan(problem), biped, settings).steps[0]
    names = [n for n, _ in PARAMETERS]
    clear = float(rec.parameters[sum(n for _, n in PARAMETERS[:names.index("clear_height")])])
    x0 = np.r_[0.0, 0.0, -settings.min_touchdown_speed, np.full(3, clear + 0.05)]
    return rec.stance, {"x0": x0, "p": rec.parameters, **Algorithm2.bounds(settings)}


def _prepare_target(out: Path) -> Path:
    """The resolved target; refuses to replace a folder that :func:`build` did not write."""
    target = out.resolve()
    if target.exists() and (not target.is_dir() or (any(target.iterdir())
                                                     and not (target / MANIFEST).exists())):
        raise CodegenError(f"--out {out}: exists and is not a phasewalk codegen folder "
                           f"(no {MANIFEST}); refusing to replace it")
    target.parent.mkdir(parents=True, exist_ok=True)
    return target


def _swap_into_place(tmp: Path, target: Path) -> None:
    """Rename the finished folder onto the target (the old one, if any, is removed after)."""
    old = None
    if target.exists():
        old = Path(tempfile.mkdtemp(dir=target.parent, prefix=f".{target.name}.old-"))
        os.replace(target, old / target.name)
    os.replace(tmp, target)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


_STEP_LABELS = {
    "x": "touchdown swing-ankle velocity [m/s] (3), then the free swing control-point "
         "heights [m] (3)",
    "f": "cost: ||post-impact hip velocity - planned CoM velocity of the next step||^2 "
         "[m^2/s^2] plus the swing-shape regularization",
    "g": "constraints (lbg <= g <= ubg): post-impact swing-ankle velocity [m/s] (3), trunk "
         "rates [rad/s] (3), swing control-point clearance [m], reach ratio at each of "
         "REACH_PHASES [-] (5), landing slope |v_xy|^2 - sigma^2 v_z^2 [m^2/s^2] (1)",
    "lam_x": "multipliers of the bounds on x",
    "lam_g": "multipliers of g",
    "lam_p": "sensitivity of the cost to the parameters p",
}


def build(problem: Problem, out_dir: str | os.PathLike[str], *, biped: Biped | None = None,
          flags: Sequence[str] = ("-O3",), name: str = "phasewalk_gen",
          replan_horizon: int | None = None,
          progress: Callable[[str], None] | None = None) -> Build:
    """Generate, compile and write a problem's pipeline library and standalone program.

    Layout of ``out_dir``: ``<name>.c``, ``<name>.h``, ``lib<name>.so`` (every Function of
    :class:`Pipeline`), ``manifest.json``, and ``standalone/`` (``solve_step.c``, the first
    step's solver as ``step_solver.c``/``.h``, ``Makefile``). Everything is built in a
    temporary folder beside ``out_dir`` and renamed into place at the end, so a failure leaves
    no partial output.

    Args:
        problem: The problem.
        out_dir: Output folder (replaced if it holds an earlier build).
        biped: The robot; None loads the problem's.
        flags: Compiler flags besides ``-fPIC -shared``.
        name: Base name of the library files.
        replan_horizon: H of the re-planning solver; None for the problem's.
        progress: Called with one line as each stage starts (building the Functions,
            generating C, compiling, the standalone program).

    Raises:
        CodegenError: No C compiler, generation or compilation failed, or ``out_dir`` is a
            folder this function did not write.
        PhasewalkError: The problem's plan or first step cannot be computed.
    """
    from phasewalk.model import load_biped
    from phasewalk.trajectory import algorithm2

    def say(line: str) -> None:
        if progress is not None:
            progress(line)

    target = _prepare_target(Path(out_dir))
    if c_compiler() is None:
        raise CodegenError("no C compiler found (set CC, or install gcc)")
    say("building the pipeline's Functions (robot, PIPM, Algorithm 2, re-plan NLP, QP data)")
    robot = load_biped(problem.urdf_path()) if biped is None else biped
    pipeline = pipeline_functions(problem, robot, replan_horizon)
    say("planning the first step for the standalone program")
    stance, inputs = _first_step(problem, robot)
    solver = pipeline.algorithm2[stance]
    kkt = nlp_certificate(algorithm2(robot, stance, "sqpmethod",
                                     algorithm2_sqp_options()).problem,
                          f"{solver.name()}_kkt")
    tmp = Path(tempfile.mkdtemp(dir=target.parent, prefix=f".{target.name}.tmp-"))
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o777 & ~umask)  # mkdtemp's 0700 would become the output folder's mode
    try:
        t0 = time.perf_counter()
        say(f"generating C for {len(pipeline.functions())} Functions")
        lib = generate_library(pipeline.functions(), tmp, name)
        t1 = time.perf_counter()
        size = lib.source.stat().st_size / 1e6
        say(f"compiling {lib.source.name} ({size:.1f} MB of C, {' '.join(flags)}; "
            "about 25 s at -O3 on a 2-core machine)")
        compile_library(lib, flags)
        t2 = time.perf_counter()
        say("writing the standalone program (Algorithm 2 solver of the first step + its KKT "
            "check)")
        step_lib = generate_library([solver, kkt], tmp / "standalone", "step_solver")
        makefile = write_standalone(
            step_lib, solver, inputs, tmp / "standalone", "solve_step",
            title=f"{solver.name()}: Algorithm 2 NLP of {problem.name}'s first step "
                  f"({stance.value} stance), generated sqpmethod/qrqp",
            labels=_STEP_LABELS, certificate=kkt)
        manifest = {"problem": problem.name, "library": f"lib{name}.so", "source": f"{name}.c",
                    "functions": list(lib.functions), "flags": list(flags),
                    "generate_seconds": t1 - t0, "compile_seconds": t2 - t1,
                    "replan_horizon": pipeline.replan_horizon,
                    "standalone": {"folder": "standalone", "program": "solve_step",
                                   "function": solver.name(),
                                   "x0": inputs["x0"].tolist(), "p": inputs["p"].tolist()}}
        (tmp / MANIFEST).write_text(json.dumps(manifest, indent=2), encoding="utf-8")
        _swap_into_place(tmp, target)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    _LOG.info("codegen %s: %d Functions, generated in %.2f s, compiled in %.1f s",
              problem.name, len(lib.functions), t1 - t0, t2 - t1)
    final = GeneratedLibrary(name, target / f"{name}.c", target / f"{name}.h",
                             target / f"lib{name}.so", lib.functions)
    return Build(target, final, pipeline, target / "standalone" / makefile.name, inputs,
                 solver.name(), t1 - t0, t2 - t1)


def load_build(out_dir: str | os.PathLike[str]) -> GeneratedLibrary:
    """The compiled library of an earlier :func:`build`, from its manifest.

    Raises:
        CodegenError: If the folder has no manifest or library.
    """
    folder = Path(out_dir)
    try:
        manifest = json.loads((folder / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError) as e:
        raise CodegenError(f"{folder}: no readable {MANIFEST} ({e})") from None
    library = folder / manifest["library"]
    if not library.exists():
        raise CodegenError(f"{folder}: {library.name} is missing")
    name = Path(manifest["source"]).stem
    return GeneratedLibrary(name, folder / f"{name}.c", folder / f"{name}.h", library,
                            tuple(manifest["functions"]))
