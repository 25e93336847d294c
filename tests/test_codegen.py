"""Tests of C code generation (codegen.py): generated twins agree with their originals."""

import dataclasses
import subprocess
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from phasewalk.cli import main
from phasewalk.codegen import (
    MANIFEST,
    CodegenError,
    build,
    c_compiler,
    compile_library,
    generate_library,
    load_build,
    write_standalone,
)
from phasewalk.control import Controller
from phasewalk.exceptions import TrajectoryError
from phasewalk.kkt import certify
from phasewalk.model import load_biped
from phasewalk.planner import plan, pushed_state, solve_replan
from phasewalk.planner.keyframes import keyframe_map, lateral_placement
from phasewalk.planner.pipm import orbital_energy, pipm_flow, travel_time
from phasewalk.problem import Stance, load_problem
from phasewalk.sim import simulate
from phasewalk.trajectory import algorithm2, generate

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


# --- the problem pipeline (build) ------------------------------------------------------------

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"
HEIGHTS_TOL = 1e-4
"""Swing heights enter Algorithm 2's cost only through ε‖D P_z‖² (ε = 1e-6): IPOPT's
stationarity tolerance leaves them ~1e-5 m from the exact optimum, so they are compared to this
[m]; the touchdown velocity, post-impact velocities and cost to 1e-6."""


@pytest.fixture(scope="module")
def uneven_build(tmp_path_factory):
    """problems/uneven_terrain.toml's pipeline built once (generate, -O3 compile, standalone)."""
    if c_compiler() is None:
        pytest.skip("no C compiler found (gcc/cc/$CC)")
    problem = load_problem(PROBLEMS / "uneven_terrain.toml")
    biped = load_biped(problem.urdf_path())
    out = tmp_path_factory.mktemp("uneven_gen") / "gen"
    result = build(problem, out, biped=biped)
    return problem, biped, result, result.pipeline.generated(result.library)


@pytest.fixture(scope="module")
def uneven_nominals(uneven_build):
    """The uneven plan's nominal trajectory by IPOPT, symbolic sqpmethod and its twin."""
    problem, biped, result, gen = uneven_build
    p = plan(problem)
    return (generate(p, biped, problem.trajectory),
            generate(p, biped, problem.trajectory, solver=result.pipeline.algorithm2),
            generate(p, biped, problem.trajectory, solver=gen.algorithm2))


def _step_x(rec) -> np.ndarray:
    return np.r_[rec.touchdown_velocity, rec.swing_control[2, 2:5]]


def _qp_inputs(rng: np.random.Generator) -> list[np.ndarray]:
    q = np.r_[rng.uniform(-0.2, 0.2, 6), rng.uniform(-0.5, 0.5, 6)]
    return [q, rng.uniform(-1, 1, 12), *(rng.uniform(-0.5, 0.5, 9) for _ in range(3)),
            rng.uniform(10, 100, 9), rng.uniform(1, 20, 9), rng.uniform(0, 1e-3, 1)]


@needs_cc
def test_build_layout_and_manifest(uneven_build):
    """build writes the library, header, manifest and standalone folder, and nothing else."""
    _, _, result, _ = uneven_build
    names = {p.name for p in result.directory.iterdir()}
    assert names == {"phasewalk_gen.c", "phasewalk_gen.h", "libphasewalk_gen.so", MANIFEST,
                     "standalone"}
    assert set(load_build(result.directory).functions) == {
        "pipm_flow", "keyframe_map", "algorithm2_left", "algorithm2_right",
        "replan_h1_keyframe", "qp_data_left", "qp_data_right"}
    assert not [p for p in result.directory.parent.iterdir() if p.name.startswith(".gen.")]


@needs_cc
def test_pipeline_twins_match_symbolic_on_random_inputs(uneven_build):
    """PIPM flow, Φ and the QP data per stance agree with their originals to 1e-10."""
    _, _, result, gen = uneven_build
    sym = result.pipeline
    rng = np.random.default_rng(11)
    pairs = [(sym.pipm_flow, gen.pipm_flow), (sym.keyframe_map, gen.keyframe_map),
             *((sym.qp_data[s], gen.qp_data[s]) for s in Stance)]
    for f, g in pairs:
        assert g.name_in() == f.name_in() and g.name_out() == f.name_out()
        for _ in range(10):
            if f.name() == "keyframe_map":
                args = [ca.DM(v) for v in (rng.uniform(0.3, 0.6), 0.0, rng.uniform(3.5, 4.2),
                                           rng.uniform(3.5, 4.2), 0.3, rng.uniform(0.3, 0.6))]
            elif f.name().startswith("qp_data"):
                args = [ca.DM(a) for a in _qp_inputs(rng)]
            else:
                args = _random_inputs(f, rng)
            for a, b in zip(f.call(args), g.call(args), strict=True):
                np.testing.assert_allclose(np.array(b), np.array(a), rtol=1e-10, atol=1e-10)


@needs_cc
def test_generated_algorithm2_reaches_the_ipopt_optimum(uneven_nominals):
    """On every uneven step the generated solver matches its symbolic original (1e-10) and
    IPOPT's optimum: cost, touchdown and post-impact velocities to 1e-6, heights to 1e-4."""
    ipopt, sqp, gen = uneven_nominals
    assert len(gen.steps) == len(ipopt.steps) == 7
    for a, s, g in zip(ipopt.steps, sqp.steps, gen.steps, strict=True):
        assert g.status.startswith("KKT_certified"), g.status
        np.testing.assert_allclose(_step_x(g), _step_x(s), atol=1e-10)
        assert abs(g.residual - a.residual) < 1e-6
        np.testing.assert_allclose(g.touchdown_velocity, a.touchdown_velocity, atol=1e-6)
        np.testing.assert_allclose(g.post_velocity, a.post_velocity, atol=1e-6)
        np.testing.assert_allclose(g.swing_control, a.swing_control, atol=HEIGHTS_TOL)


@needs_cc
def test_generated_algorithm2_failure_is_a_trajectory_error(uneven_build, uneven_nominals):
    """Infeasible bounds: the generated solver's (stats-less) output fails its KKT
    certificate and raises TrajectoryError."""
    problem, biped, _, gen = uneven_build
    rec = uneven_nominals[0].steps[0]
    a2 = algorithm2(biped, rec.stance, gen.algorithm2)
    # Post-impact trunk rates and swing velocities (nearly) zero: no touchdown gives that.
    tight = dataclasses.replace(problem.trajectory, max_trunk_rate=1e-6,
                                max_swing_velocity=1e-4, min_touchdown_speed=1e-4)
    with pytest.raises(TrajectoryError, match="KKT_violated"):
        a2.solve(rec.parameters, tight, _step_x(rec), step=rec.index)


@needs_cc
def test_generated_replan_matches_ipopt_after_push(uneven_build):
    """The generated H = 1 re-plan after the Section 7.3 push reaches IPOPT's cost (1e-6)
    and the symbolic sqpmethod's solution (1e-10)."""
    _, _, _, gen = uneven_build
    problem = load_problem(PROBLEMS / "push_recovery.toml")
    nominal = plan(problem)
    t, state = pushed_state(nominal, problem.push)
    r = problem.replanning
    ip = solve_replan(nominal, problem.planner, r, t, state)
    sq = solve_replan(nominal, problem.planner, r, t, state, solver="sqpmethod")
    gn = solve_replan(nominal, problem.planner, r, t, state, solver=gen.replan)
    assert gn.status.startswith("KKT_certified"), gn.status
    assert gn.cost == pytest.approx(ip.cost, abs=1e-6)
    assert gn.cost == pytest.approx(sq.cost, abs=1e-10)
    np.testing.assert_allclose(gn.keyframes.foot_x, sq.keyframes.foot_x, atol=1e-10)


@needs_cc
def test_standalone_program_prints_the_optimum(uneven_build, uneven_nominals):
    """make builds the standalone C program, which prints step 1's optimum (IPOPT's to 1e-6
    in the touchdown velocity, 1e-4 in the heights; the Python twin's to 1e-10)."""
    _, _, result, gen = uneven_build
    proc = subprocess.run(["make", "-s", "-C", str(result.makefile.parent), "run"],
                          capture_output=True, text=True, check=True)
    line = next(ln for ln in proc.stdout.splitlines() if ln.startswith("x ="))
    x = np.array([float(v) for v in line.split("=")[1].split()])
    twin = gen.algorithm2[uneven_nominals[0].steps[0].stance](**result.first_step)
    np.testing.assert_allclose(x, np.array(twin["x"]).ravel(), atol=1e-10)
    ipopt_x = _step_x(uneven_nominals[0].steps[0])
    np.testing.assert_allclose(x[:3], ipopt_x[:3], atol=1e-6)
    np.testing.assert_allclose(x[3:], ipopt_x[3:], atol=HEIGHTS_TOL)


@needs_cc
def test_simulation_with_generated_functions_matches_symbolic(uneven_build, uneven_nominals):
    """The uneven-terrain simulation with the generated Algorithm 2 solvers and QP data
    matches the run with their symbolic originals to 1e-6 in every state and tick time."""
    problem, biped, result, gen = uneven_build
    _, sqp, twin = uneven_nominals
    sym_run = simulate(problem, sqp, biped=biped,
                       controller=Controller(biped, problem.control,
                                             qp_data=result.pipeline.qp_data))
    gen_run = simulate(problem, twin, biped=biped,
                       controller=Controller(biped, problem.control, qp_data=gen.qp_data))
    assert sym_run.outcome.completed and gen_run.outcome.completed
    assert sym_run.q.shape == gen_run.q.shape
    np.testing.assert_allclose(gen_run.t, sym_run.t, atol=1e-6)
    np.testing.assert_allclose(gen_run.q, sym_run.q, atol=1e-6)
    np.testing.assert_allclose(gen_run.v, sym_run.v, atol=1e-6)
    np.testing.assert_allclose(gen_run.tau, sym_run.tau, atol=1e-6)


def test_failed_build_leaves_nothing_behind(tmp_path, monkeypatch):
    """A compiler that fails gives a CodegenError and no output or temporary folder."""
    monkeypatch.setenv("CC", "false")
    problem = load_problem(PROBLEMS / "flat_terrain.toml")
    with pytest.raises(CodegenError, match="failed"):
        build(problem, tmp_path / "gen")
    assert list(tmp_path.iterdir()) == []


def test_cli_codegen_refuses_a_foreign_folder(tmp_path, capsys):
    """phasewalk codegen into a non-codegen folder: one error line, exit 2, folder intact."""
    (tmp_path / "mine.txt").write_text("keep", encoding="utf-8")
    status = main(["codegen", str(PROBLEMS / "flat_terrain.toml"), "--out", str(tmp_path)])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(err) == 1 and "refusing to replace" in err[0]
    assert (tmp_path / "mine.txt").read_text(encoding="utf-8") == "keep"



def _certified_solve(solver: ca.Function, certificate: ca.Function, args: dict) -> dict:
    """What ``Algorithm2.solve`` does with a generated (stats-less) twin: one call, accepted
    by the KKT certificate (stationarity 1e-8, complementarity 1e-6), else one restart from
    where it stopped without multipliers; returns the accepted output or raises."""
    out = solver(**args)
    ok, status = certify(certificate, out, args, dual_tol=1e-8, complementarity_tol=1e-6)
    if not ok:
        out = solver(**{**args, "x0": out["x"]})
        ok, status = certify(certificate, out, args, dual_tol=1e-8, complementarity_tol=1e-6)
    assert ok, status
    return out


@pytest.mark.parametrize("name", ["uneven_terrain", "push_recovery"])
def test_generated_sqp_certifies_from_the_naive_touchdown(name: str) -> None:
    """The generated Algorithm 2's algorithm (``sqpmethod``/``qrqp`` with
    ``algorithm2_sqp_options``, run symbolically) from where the bench starts it (naive
    touchdown, the nominal's heights) passes the KKT certificate on every step of the verbatim
    and the keyframe-optimized plan and lands on IPOPT's touchdown velocity (1e-6). With
    qrqp's warm start keeping the ±DBL_MIN placeholder multipliers (``min_lam`` 0) it stopped
    at stationarity 2.5e-7 on step 3 of both verbatim plans (and on steps 1, 2 and 6 of the
    optimized uneven plan)."""
    from phasewalk.codegen import algorithm2_sqp_options
    from phasewalk.kkt import nlp_certificate
    from phasewalk.trajectory.algorithm2_solver import Algorithm2
    from phasewalk.trajectory.reach import terrain_plan

    problem = load_problem(PROBLEMS / f"{name}.toml")
    biped = load_biped(problem.urdf_path())
    settings = problem.trajectory
    bounds = Algorithm2.bounds(settings)
    plans = {"verbatim": plan(problem)}
    if name == "uneven_terrain":
        plans["optimized"] = terrain_plan(problem, biped).plan
    for which, p in plans.items():
        for rec in generate(p, biped, settings).steps:
            nlp = algorithm2(biped, rec.stance).problem
            sqp = ca.nlpsol(f"a2_{rec.stance.value}", "sqpmethod", nlp, algorithm2_sqp_options())
            x0 = np.r_[0.0, 0.0, -settings.min_touchdown_speed, rec.swing_control[2, 2:5]]
            out = _certified_solve(sqp, nlp_certificate(nlp, "kkt"),
                                   {"x0": x0, "p": rec.parameters, **bounds})
            np.testing.assert_allclose(np.array(out["x"]).ravel()[:3], rec.touchdown_velocity,
                                       atol=1e-6, err_msg=f"{which} step {rec.index}")
