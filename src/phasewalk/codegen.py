"""C code generation of phasewalk's symbolic layers (design.md, "Outputs").

Every layer is a ``casadi.Function``; this module writes a set of them as one C source and
header (``casadi.CodeGenerator``), compiles them with the system C compiler
(``-O3 -fPIC -shared``) into a shared library, loads them back with ``casadi.external`` as drop-in
twins, and writes a standalone C program plus Makefile that calls one generated Function (the
Algorithm 2 solver of the problem's first step) with fixed inputs and prints its outputs —
buildable and runnable with no Python.

NLP solvers generate as self-contained C when they use ``sqpmethod`` with the ``qrqp`` QP solver
(no IPOPT or other third-party library is linked).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from phasewalk.exceptions import PhasewalkError

__all__ = [
    "CodegenError",
    "GeneratedLibrary",
    "c_compiler",
    "compile_library",
    "generate_library",
    "write_standalone",
]


class CodegenError(PhasewalkError):
    """Generating, compiling or loading C code failed."""


def c_compiler() -> str | None:
    """The C compiler to use (``$CC``, else gcc, else cc), or None when there is none."""
    for cand in (os.environ.get("CC"), "gcc", "cc"):
        if cand and shutil.which(cand):
            return shutil.which(cand)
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
        cwd = os.getcwd()
        try:
            os.chdir(tmp)  # CodeGenerator writes into the working directory
            cg = ca.CodeGenerator(f"{name}.c", {"with_header": True})
            for f in functions:
                cg.add(f)
            cg.generate()
        except RuntimeError as e:
            raise CodegenError(f"casadi could not generate {name!r}: {e}") from None
        finally:
            os.chdir(cwd)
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


def _c_number(v: float) -> str:
    if np.isposinf(v):
        return "INFINITY"
    if np.isneginf(v):
        return "-INFINITY"
    return repr(float(v))


def _c_array(values: np.ndarray) -> str:
    vals = np.asarray(values, dtype=float).ravel(order="F")
    return "{" + ", ".join(_c_number(v) for v in vals) + "}" if vals.size else "{0}"


def write_standalone(lib: GeneratedLibrary, function: ca.Function,
                     inputs: Mapping[str, np.ndarray], out_dir: str | os.PathLike[str],
                     program: str = "solve_step") -> Path:
    """Write a C program and Makefile that call one generated Function and print its outputs.

    The program links the generated source statically; ``make`` builds it and ``make run`` runs
    it. Each output is printed as ``name = v0 v1 ...`` with 17 significant digits.

    Args:
        lib: The generated (not necessarily compiled) library holding ``function``.
        function: The Function to call (its name is the C entry point).
        inputs: Numeric values of its inputs by name (missing inputs take the Function's
            defaults, e.g. ±inf bounds of an NLP solver).
        out_dir: Folder for ``<program>.c`` and ``Makefile``.
        program: Name of the executable.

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
    res_decl, res_print = [], []
    for i, n in enumerate(function.name_out()):
        nnz = max(function.sparsity_out(i).nnz(), 1)
        res_decl.append(f"  static casadi_real out_{i}[{nnz}];")
        res_print.append(
            f'  printf("{n} =");\n  for (int k = 0; k < {function.sparsity_out(i).nnz()}; ++k) '
            f'printf(" %.17g", out_{i}[k]);\n  printf("\\n");')
    src = f"""/* Generated by phasewalk: calls {fname} from {lib.source.name} and prints its outputs. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include "{lib.header.name}"

int main(void) {{
{chr(10).join(decl)}
{chr(10).join(res_decl)}
  const casadi_real* arg[{fname}_SZ_ARG];
  casadi_real* res[{fname}_SZ_RES];
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  {fname}_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
  casadi_int* iw = (casadi_int*)malloc(sizeof(casadi_int) * (sz_iw > 0 ? sz_iw : 1));
  casadi_real* w = (casadi_real*)malloc(sizeof(casadi_real) * (sz_w > 0 ? sz_w : 1));
  const casadi_real* ins[] = {{{", ".join(args)}}};
  for (int i = 0; i < {function.n_in()}; ++i) arg[i] = ins[i];
  casadi_real* outs[] = {{{", ".join(f"out_{i}" for i in range(function.n_out()))}}};
  for (int i = 0; i < {function.n_out()}; ++i) res[i] = outs[i];
  {fname}_incref();
  int mem = {fname}_checkout();
  int flag = {fname}(arg, res, iw, w, mem);
  {fname}_release(mem);
  {fname}_decref();
  free(iw);
  free(w);
  if (flag) {{
    fprintf(stderr, "{fname} returned %d\\n", flag);
    return 1;
  }}
{chr(10).join(res_print)}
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
