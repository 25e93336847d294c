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

The library machinery (generate, compile, cache, load) lives in :mod:`phasewalk.codegen_library`
and the standalone program in :mod:`phasewalk.codegen_standalone`; every name is importable
from here.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import casadi as ca
import numpy as np

from phasewalk.codegen_ipopt import compiled_ipopt_algorithm2
from phasewalk.codegen_library import (
    CodegenError,
    GeneratedLibrary,
    c_compiler,
    cached_library,
    compile_library,
    generate_library,
)
from phasewalk.codegen_standalone import write_standalone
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
