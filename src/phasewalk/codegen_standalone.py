"""The standalone C program that calls one generated Function, buildable with no Python.

A ``main`` and Makefile call the Function with fixed inputs and print its outputs (and, for an
NLP solver, its KKT certificate).

Part of :mod:`phasewalk.codegen`, which re-exports every name.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import casadi as ca
import numpy as np

from phasewalk.codegen_library import CodegenError, GeneratedLibrary

__all__ = ["write_standalone"]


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
