"""Generated C libraries: generate, compile, cache and load.

A set of ``casadi.Function`` is written as one C source and header, compiled into a shared
library (cached by the digest of its source) and loaded back with ``casadi.external``.

Part of :mod:`phasewalk.codegen`, which re-exports every name.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

from phasewalk.exceptions import PhasewalkError

__all__ = ["CodegenError", "GeneratedLibrary", "c_compiler", "cached_library", "compile_library",
           "generate_library"]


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
