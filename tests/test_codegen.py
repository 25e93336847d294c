"""Tests of C code generation (codegen.py): generated twins agree with their originals."""

import subprocess

import casadi as ca
import numpy as np
import pytest

from phasewalk.codegen import (
    CodegenError,
    c_compiler,
    compile_library,
    generate_library,
    write_standalone,
)
from phasewalk.planner.keyframes import keyframe_map, lateral_placement
from phasewalk.planner.pipm import orbital_energy, pipm_flow, travel_time

needs_cc = pytest.mark.skipif(c_compiler() is None, reason="no C compiler found (gcc/cc/$CC)")


def _toy_solver() -> ca.Function:
    x, p = ca.SX.sym("x", 2), ca.SX.sym("p")
    nlp = {"x": x, "p": p, "f": (x[0] - p) ** 2 + (x[1] - 1) ** 2 + x[0] * x[1],
           "g": x[0] + x[1]}
    opts = {"qpsol": "qrqp", "qpsol_options": {"print_iter": False, "print_header": False},
            "print_header": False, "print_iteration": False, "print_time": False}
    return ca.nlpsol("toy", "sqpmethod", nlp, opts)


@pytest.fixture(scope="module")
def planner_lib(tmp_path_factory):
    """The planner's Functions generated and compiled once."""
    funcs = [pipm_flow(38.0, 9.81), keyframe_map(), lateral_placement(), orbital_energy(),
             travel_time()]
    out = tmp_path_factory.mktemp("planner_gen")
    return funcs, compile_library(generate_library(funcs, out, "planner_gen"))


def _random_inputs(f: ca.Function, rng: np.random.Generator) -> list[ca.DM]:
    return [ca.DM(rng.uniform(0.1, 1.0, f.sparsity_in(i).shape)) for i in range(f.n_in())]


@needs_cc
def test_generated_planner_functions_match_symbolic(planner_lib):
    """Each generated planner Function agrees with its symbolic original to 1e-10."""
    funcs, lib = planner_lib
    rng = np.random.default_rng(7)
    for f in funcs:
        g = lib.load(f.name())
        assert g.name_in() == f.name_in() and g.name_out() == f.name_out()
        for _ in range(20):
            args = _random_inputs(f, rng)
            if f.name() == "keyframe_map":  # a valid step: feet 0.3 m apart, ω ≈ 4
                args = [ca.DM(v) for v in (rng.uniform(0.3, 0.6), 0.0, rng.uniform(3.5, 4.2),
                                           rng.uniform(3.5, 4.2), 0.3, rng.uniform(0.3, 0.6))]
            for a, b in zip(f.call(args), g.call(args), strict=True):
                np.testing.assert_allclose(np.array(b), np.array(a), rtol=1e-10, atol=1e-10)


@needs_cc
def test_generated_nlp_solver_and_standalone_program(tmp_path):
    """A generated sqpmethod/qrqp solver matches the Python solver, from Python and from C."""
    s = _toy_solver()
    lib = compile_library(generate_library([s], tmp_path / "lib", "toy_gen"))
    args = {"x0": [0.0, 0.0], "p": 2.0, "lbg": -1.0, "ubg": 1.0}
    ref = s(**args)
    gen = lib.load("toy")(**args)
    np.testing.assert_allclose(np.array(gen["x"]), np.array(ref["x"]), atol=1e-10)
    makefile = write_standalone(lib, s, args, tmp_path / "app", program="toy_main")
    proc = subprocess.run(["make", "-s", "-C", str(makefile.parent), "run"],
                          capture_output=True, text=True, check=True)
    line = next(ln for ln in proc.stdout.splitlines() if ln.startswith("x ="))
    np.testing.assert_allclose([float(v) for v in line.split("=")[1].split()],
                               np.array(ref["x"]).ravel(), atol=1e-12)


def test_duplicate_names_and_missing_functions_are_errors(tmp_path):
    """Duplicate Function names and unknown names give a CodegenError."""
    f = orbital_energy()
    with pytest.raises(CodegenError, match="duplicate"):
        generate_library([f, f], tmp_path)
    lib = generate_library([f], tmp_path, "one")
    with pytest.raises(CodegenError, match="not compiled"):
        lib.load("orbital_energy")
    with pytest.raises(CodegenError, match="no Function"):
        write_standalone(lib, travel_time(), {}, tmp_path / "app")
