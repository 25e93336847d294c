"""The chained Algorithm 2 path (trajectory/chain.py) against the step-by-step Python path."""

from __future__ import annotations

import numpy as np
import pytest

from phasewalk.bundled import bundled_problem
from phasewalk.codegen import c_compiler
from phasewalk.model import load_biped
from phasewalk.packing import layout_size
from phasewalk.planner import ReplanSolver, plan
from phasewalk.problem import Stance, load_problem
from phasewalk.trajectory import chain as chain_module
from phasewalk.trajectory import chain_run, chain_solve, complete, generate, regenerate
from phasewalk.trajectory.sole import SoleGround

needs_cc = pytest.mark.skipif(c_compiler() is None, reason="no C compiler found (gcc/cc/$CC)")


@pytest.fixture(scope="module")
def setup():
    """The push problem, its robot and its IPOPT nominal."""
    problem = load_problem(bundled_problem("push_recovery.toml"))
    biped = load_biped(problem.urdf_path())
    nominal = generate(plan(problem), biped, problem.trajectory)
    return problem, biped, nominal


def test_sole_heights_function_matches_sole_ground(setup):
    """The generated heights' expression is SoleGround.heights (numpy) on the push problem's
    ground, with and without the ankle window, over a range of touchdown velocities."""
    problem, biped, nominal = setup
    fn = chain_module.sole_heights_function()
    patches = chain_module._patches(nominal.ground)
    consts = [biped.foot.length / 2 + chain_module.SOLE_REACH_MARGIN,
              problem.trajectory.sole_clearance, problem.trajectory.clearance]
    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(40):
        lift_x = rng.uniform(-0.1, 1.2)
        land_x = lift_x + rng.uniform(0.2, 0.45)
        lift_v = rng.uniform(-0.5, 1.5, 3)
        duration = rng.uniform(0.25, 0.45)
        for window in (None, (0.25, 0.75)):
            sole = SoleGround.of(nominal.ground, biped.foot.length,
                                 problem.trajectory.sole_clearance, [lift_x, 0, 0], lift_v,
                                 [land_x, 0, 0], duration, problem.trajectory.clearance,
                                 window)
            if sole is None:
                continue
            v = np.array([rng.uniform(-1.0, 2.0), 0.0, -0.3])
            data = [1.0, lift_x, lift_v[0], land_x, duration, 0.0 if window is None else 1.0]
            got = np.asarray(fn(v[0], data, patches, consts)).ravel()
            np.testing.assert_allclose(got, sole.heights(v), rtol=0, atol=1e-12)
            checked += 1
    assert checked > 20


@needs_cc
def test_chained_replan_gives_the_python_paths_references(setup, monkeypatch):
    """Re-plans of pushes in step 3: the re-planned step and the next (one chained call), then
    the rest of the horizon, through the generated chains, give the same records as the
    step-by-step path with the same generated solver (references to 1e-9); the chains accept
    the steps themselves (the step-by-step path is called only for a step a chain does not
    accept: here on none of the six pushes)."""
    problem, biped, nominal = setup
    chained = chain_module.chained_algorithm2(biped)
    r = problem.replanning
    solver = ReplanSolver(r.horizon, r.strategy, problem.planner.gravity)
    s3 = next(s for s in nominal.plan.steps if s.index == 3)
    compared, fallbacks = 0, []
    stepwise_run = chain_run._run
    # (0.25, 0.3) and (0.3, 0.3): a step whose first solve stalls (the restart) and one whose
    # sole heights change (the second pass), both in the chain since retry_function
    pushes = ((0.15, 0.3), (0.2, 0.5), (0.25, 0.7), (0.3, 0.5), (0.25, 0.3), (0.3, 0.3))
    for mag, phase in pushes:
        t = s3.t_start + phase * s3.duration
        p, dp, _ = nominal.step_reference(3, t)
        start = np.r_[p[0:3] + nominal.com_offset, dp[0:3] + [mag, 0.0, 0.0]]
        res = solver.solve(nominal.plan, problem.planner, r, t, start, step=3,
                           swing_foot=p[6:9])
        stepwise = dict(chained.solvers)
        ref_first = regenerate(nominal, res.plan, biped, from_step=3, solver=stepwise, steps=2)
        ref_full = complete(ref_first, biped, solver=stepwise, previous=nominal)
        calls: list[int] = []

        def counted(*args, calls=calls, **kwargs):
            calls.append(args[4])  # the plan step it starts from
            return stepwise_run(*args, **kwargs)

        with monkeypatch.context() as m:
            m.setattr(chain_run, "_run", counted)
            first = regenerate(nominal, res.plan, biped, from_step=3, solver=chained, steps=2)
            full = complete(first, biped, solver=chained, previous=nominal)
        fallbacks.append(calls)
        assert [s.index for s in first.steps] == [s.index for s in ref_first.steps]
        assert len(full.steps) == len(ref_full.steps) == len(nominal.steps)
        for a, b in zip(full.steps, ref_full.steps, strict=True):
            np.testing.assert_allclose(a.reference, b.reference, rtol=0, atol=1e-9)
            np.testing.assert_allclose(a.v_plus, b.v_plus, rtol=0, atol=1e-9)
            if a.index >= 3:  # the regenerated steps (1 and 2 are the nominal's, kept)
                assert a.status.startswith("KKT_certified")
                compared += 1
    assert compared == len(pushes) * 5
    assert not any(fallbacks), fallbacks


@needs_cc
def test_reach_function_agrees_with_the_exact_check(setup):
    """reach_<stance> is 1 only where unreachable_samples finds nothing, over the nominal's
    steps and the same steps with the landing foot moved out of the legs' reach."""
    from phasewalk.trajectory.output_functions import sampled_outputs, unreachable_samples

    problem, biped, nominal = setup
    fns = {s: chain_module.reach_function(biped, s) for s in Stance}
    seen = {0: 0, 1: 0}
    for rec in nominal.steps:
        for dx in (0.0, 0.6):
            theta = rec.reference.copy()
            theta[-39:-18] = (np.asarray(rec.swing_control) + [[dx], [0.0], [0.0]]).ravel("F")
            ok = float(fns[rec.stance](theta))
            ts = np.linspace(theta[0], theta[1], 11)
            p, dp, _ = sampled_outputs(biped, ts, theta)
            bad = unreachable_samples(biped, rec.stance, p, dp, rec.stance_ankle)
            if ok == 1.0:
                assert not bad
            seen[int(ok)] += 1
            if dx == 0.0:
                assert ok == 1.0  # the nominal is within reach, its bound clear
            else:
                assert bad and ok == 0.0
    assert seen[0] > 0 and seen[1] > 0


@needs_cc
def test_compiled_ipopt_algorithm2(setup):
    """IPOPT over the generated callbacks gives the symbolic IPOPT's solution (same
    iterates); with the re-plan options (adaptive barrier) a KKT point to the generated
    solvers' tolerance whose touchdown velocity is the default's to 1e-7 m/s and whose nearly
    free swing heights are within 1 mm."""
    from phasewalk.codegen import compiled_ipopt_algorithm2
    from phasewalk.kkt import certify, nlp_certificate
    from phasewalk.trajectory import Algorithm2, algorithm2
    from phasewalk.trajectory.solver_options import replan_ipopt_options

    problem, biped, nominal = setup
    default = compiled_ipopt_algorithm2(biped)
    warm = compiled_ipopt_algorithm2(biped, replan_ipopt_options())
    bounds = Algorithm2.bounds(problem.trajectory)
    for rec in nominal.steps[2:5]:
        a = algorithm2(biped, rec.stance)
        x0 = np.r_[rec.touchdown_velocity + [0.1, 0.0, 0.0], np.asarray(rec.swing_control)[2, 2:5]]
        args = {"x0": x0, "p": rec.parameters, **bounds}
        ref = a.solver(**args)
        got = default[rec.stance].solver(**args)
        assert default[rec.stance].solver.stats()["success"]
        np.testing.assert_allclose(np.asarray(got["x"]), np.asarray(ref["x"]), rtol=0,
                                   atol=1e-12)
        out = warm[rec.stance].solver(**args)
        assert warm[rec.stance].solver.stats()["success"]
        ok, status = certify(nlp_certificate(a.problem, "kkt"), out, args, dual_tol=1e-8,
                             complementarity_tol=1e-6)
        assert ok, status
        x, xr = np.asarray(out["x"]).ravel(), np.asarray(ref["x"]).ravel()
        np.testing.assert_allclose(x[:3], xr[:3], rtol=0, atol=1e-7)
        np.testing.assert_allclose(x[3:], xr[3:], rtol=0, atol=1e-3)


@needs_cc
def test_replan_ipopt_options_start_at_the_old_solution(setup):
    """The re-planned step and the next of five pushes, solved from the old solution with
    the re-plan options (probing oracle, IPOPT's primal warm start): KKT points whose
    touchdown velocities are the default options' to 1e-7 m/s (measured 7e-9) and whose
    nearly free heights are within 1 mm (measured 2e-4 m), in 101 iterations (measured;
    111 without the warm start, 128 with the quality-function oracle, 111 with the options
    before, 266 with the defaults)."""
    from phasewalk.codegen import compiled_ipopt_algorithm2
    from phasewalk.kkt import certify, nlp_certificate
    from phasewalk.trajectory import Algorithm2, algorithm2
    from phasewalk.trajectory.regeneration import _guesses
    from phasewalk.trajectory.solver_options import replan_ipopt_options

    problem, biped, nominal = setup
    default = compiled_ipopt_algorithm2(biped)
    warm = compiled_ipopt_algorithm2(biped, replan_ipopt_options())
    bounds = Algorithm2.bounds(problem.trajectory)
    certificates = {s: nlp_certificate(algorithm2(biped, s).problem, "kkt") for s in Stance}
    old = _guesses(nominal)
    r = problem.replanning
    replan = ReplanSolver(r.horizon, r.strategy, problem.planner.gravity)
    s3 = next(s for s in nominal.plan.steps if s.index == 3)
    iterations = []
    for mag, phase in ((0.15, 0.3), (0.25, 0.7), (0.3, 0.5), (0.2, 0.9), (0.3, 0.3)):
        t = s3.t_start + phase * s3.duration
        p, dp, _ = nominal.step_reference(3, t)
        start = np.r_[p[0:3] + nominal.com_offset, dp[0:3] + [mag, 0.0, 0.0]]
        res = replan.solve(nominal.plan, problem.planner, r, t, start, step=3,
                           swing_foot=p[6:9])
        first = regenerate(nominal, res.plan, biped, from_step=3, solver=default, steps=2)
        for rec in (q for q in first.steps if q.index >= 3):
            args = {"x0": old[rec.index], "p": rec.parameters, **bounds}
            solver = warm[rec.stance].solver
            out = solver(**args)
            assert solver.stats()["success"]
            iterations.append(solver.stats()["iter_count"])
            ok, status = certify(certificates[rec.stance], out, args, dual_tol=1e-8,
                                 complementarity_tol=1e-6)
            assert ok, status
            ref = np.asarray(default[rec.stance].solver(**args)["x"]).ravel()
            x = np.asarray(out["x"]).ravel()
            np.testing.assert_allclose(x[:3], ref[:3], rtol=0, atol=1e-7)
            np.testing.assert_allclose(x[3:], ref[3:], rtol=0, atol=1e-3)
    assert len(iterations) == 10
    assert sum(iterations) <= 105, iterations


@needs_cc
def test_ipopt_chain_starts_the_next_step_at_the_old_multipliers(setup):
    """A re-plan by IPOPT with the re-plan options (chained path) starts the step after the
    re-planned one at the old solution's multipliers, which the nominal's records keep: the
    same solutions as from the primal start alone (touchdown velocities and swing control
    points to 1e-10, measured 5e-12 m/s and 5e-13 m on the bench's 16 pushes) in fewer
    iterations (measured 6 against 7-9 per push), on the chained and the step-by-step path;
    the re-planned step, which starts
    mid-swing, takes none (from its old multipliers, of a swing from lift-off: 187 against
    172 iterations over the bench's 16 pushes)."""
    import dataclasses

    from phasewalk.codegen import compiled_ipopt_algorithm2
    from phasewalk.trajectory import NominalTrajectory
    from phasewalk.trajectory.chain_ipopt import ipopt_chained
    from phasewalk.trajectory.solver_options import replan_ipopt_options

    problem, biped, nominal = setup
    assert all(r.multipliers is not None and r.multipliers[0].shape == (6,)
               and r.multipliers[1].shape == (43,) for r in nominal.steps)
    bare = NominalTrajectory(nominal.plan, tuple(dataclasses.replace(r, multipliers=None)
                                                 for r in nominal.steps),
                             nominal.settings, nominal.com_offset, nominal.ground)
    solvers = compiled_ipopt_algorithm2(biped, replan_ipopt_options())
    lean = ipopt_chained(biped, solvers)
    r = problem.replanning
    replan = ReplanSolver(r.horizon, r.strategy, problem.planner.gravity)
    s3 = next(s for s in nominal.plan.steps if s.index == 3)
    chain = lean.chains[(s3.stance, 2)]
    for mag, phase in ((0.15, 0.3), (0.25, 0.7), (0.3, 0.5)):
        t = s3.t_start + phase * s3.duration
        p, dp, _ = nominal.step_reference(3, t)
        start = np.r_[p[0:3] + nominal.com_offset, dp[0:3] + [mag, 0.0, 0.0]]
        res = replan.solve(nominal.plan, problem.planner, r, t, start, step=3,
                           swing_foot=p[6:9])
        out, iterations = [], []
        for old in (nominal, bare):
            first = regenerate(old, res.plan, biped, from_step=3, solver=lean, steps=2)
            out.append([q for q in first.steps if q.index >= 3])
            iterations.append(list(chain.iterations))
        (warm, cold), (it_warm, it_cold) = out, iterations
        regenerate(nominal, res.plan, biped, from_step=3, solver=solvers, steps=2)
        assert solvers[s3.stance.other].solver.stats()["iter_count"] == it_warm[1]  # _run too
        assert len(warm) == len(cold) == 2 and len(it_warm) == len(it_cold) == 2
        assert it_warm[0] == it_cold[0]  # the re-planned step: the same start
        assert it_warm[1] < it_cold[1], (it_warm, it_cold)
        for a, b in zip(warm, cold, strict=True):
            np.testing.assert_allclose(a.touchdown_velocity, b.touchdown_velocity, rtol=0,
                                       atol=1e-10)
            np.testing.assert_allclose(a.swing_control, b.swing_control, rtol=0, atol=1e-10)
            assert a.multipliers is not None and a.status == "Solve_Succeeded"


@needs_cc
def test_ipopt_chain_gives_the_step_by_step_ipopt_records(setup):
    """The chained path with IPOPT (chain_ipopt, compiled callbacks, re-plan options) gives
    the step-by-step path's records with the same solvers: references to 1e-9, the same
    statuses."""
    from phasewalk.codegen import compiled_ipopt_algorithm2
    from phasewalk.trajectory.chain_ipopt import ipopt_chained
    from phasewalk.trajectory.solver_options import replan_ipopt_options

    problem, biped, nominal = setup
    solvers = compiled_ipopt_algorithm2(biped, replan_ipopt_options())
    lean = ipopt_chained(biped, solvers)
    r = problem.replanning
    replan = ReplanSolver(r.horizon, r.strategy, problem.planner.gravity)
    s3 = next(s for s in nominal.plan.steps if s.index == 3)
    for mag, phase in ((0.15, 0.3), (0.25, 0.7)):
        t = s3.t_start + phase * s3.duration
        p, dp, _ = nominal.step_reference(3, t)
        start = np.r_[p[0:3] + nominal.com_offset, dp[0:3] + [mag, 0.0, 0.0]]
        res = replan.solve(nominal.plan, problem.planner, r, t, start, step=3,
                           swing_foot=p[6:9])
        out = []
        for solver in (solvers, lean):
            first = regenerate(nominal, res.plan, biped, from_step=3, solver=solver, steps=2)
            out.append(complete(first, biped, solver=solver, previous=nominal))
        for a, b in zip(*(o.steps for o in out), strict=True):
            np.testing.assert_allclose(a.reference, b.reference, rtol=0, atol=1e-9)
            assert a.status == b.status
        assert out[1].steps[-1].status == "Solve_Succeeded"


@needs_cc
@pytest.mark.parametrize("rejected", [0, 1, 3])
def test_chain_hands_over_to_the_step_by_step_path(setup, monkeypatch, rejected):
    """A step the chain does not accept (here forced: the re-planned step, the next, or the
    second of the rest) and the ones after it come from the step-by-step path, with the
    lift-off state, trunk rates and starts of the accepted steps: the same records."""
    problem, biped, nominal = setup
    chained = chain_module.chained_algorithm2(biped)
    r = problem.replanning
    replan = ReplanSolver(r.horizon, r.strategy, problem.planner.gravity)
    s3 = next(s for s in nominal.plan.steps if s.index == 3)
    t = s3.t_start + 0.5 * s3.duration
    p, dp, _ = nominal.step_reference(3, t)
    start = np.r_[p[0:3] + nominal.com_offset, dp[0:3] + [0.2, 0.0, 0.0]]
    res = replan.solve(nominal.plan, problem.planner, r, t, start, step=3, swing_foot=p[6:9])
    stepwise = dict(chained.solvers)
    ref = complete(regenerate(nominal, res.plan, biped, from_step=3, solver=stepwise, steps=2),
                   biped, solver=stepwise, previous=nominal)
    record = chain_run._record
    handed: list[int] = []

    def refuse(plan, j, *args, **kwargs):
        if j == rejected and not handed:
            handed.append(j)
            return None
        return record(plan, j, *args, **kwargs)

    monkeypatch.setattr(chain_run, "_record", refuse)
    got = complete(regenerate(nominal, res.plan, biped, from_step=3, solver=chained, steps=2),
                   biped, solver=chained, previous=nominal)
    assert handed == [rejected]
    for a, b in zip(got.steps, ref.steps, strict=True):
        np.testing.assert_allclose(a.reference, b.reference, rtol=0, atol=1e-9)
        np.testing.assert_allclose(a.v_plus, b.v_plus, rtol=0, atol=1e-9)


def test_retry_restarts_through_the_subset_solve(setup):
    """The stalled step of the bench's p99 push (+0.25 m/s at 30 % of step 3: step 4's full
    solve from its old solution stops at primal 5e-3): the retry restarted through the
    subset-first solve reaches the point of the full restart (to 1e-12, measured 9e-17) and
    passes the full KKT certificate (symbolic sqpmethod, the generated solver's options)."""
    import casadi as ca

    from phasewalk.codegen import algorithm2_sqp_options
    from phasewalk.kkt import certify, nlp_certificate
    from phasewalk.trajectory import Algorithm2, algorithm2
    from phasewalk.trajectory.algorithm2_nlp import (
        SOLE_PHASES,
        sole_subset_problem,
        unpack_parameters,
    )
    from phasewalk.trajectory.regeneration import _guesses

    problem, biped, nominal = setup
    opts = algorithm2_sqp_options()
    r = problem.replanning
    replan = ReplanSolver(r.horizon, r.strategy, problem.planner.gravity)
    s3 = next(s for s in nominal.plan.steps if s.index == 3)
    t = s3.t_start + 0.3 * s3.duration
    p, dp, _ = nominal.step_reference(3, t)
    start = np.r_[p[0:3] + nominal.com_offset, dp[0:3] + [0.25, 0.0, 0.0]]
    res = replan.solve(nominal.plan, problem.planner, r, t, start, step=3, swing_foot=p[6:9])
    first = regenerate(nominal, res.plan, biped, from_step=3, steps=2)
    rec = next(q for q in first.steps if q.index == 4)
    a2 = algorithm2(biped, rec.stance, "sqpmethod", opts)
    sub = ca.nlpsol("subset", "sqpmethod",
                    sole_subset_problem(a2.problem, chain_module.SUBSET_ROWS), opts)
    cert = nlp_certificate(a2.problem, "kkt")
    heights = chain_module.sole_heights_function()
    b = Algorithm2.bounds(problem.trajectory)
    args = {"x0": _guesses(nominal)[4], "p": rec.parameters, **b}
    stalled = a2.solver(**args)
    assert not certify(cert, stalled, args, dual_tol=1e-8, complementarity_tol=1e-6)[0]
    y = np.concatenate([np.asarray(stalled[k]).ravel() for k in ("x", "lam_x", "lam_g")])
    rest = [rec.parameters, b["lbx"], b["ubx"], b["lbg"], b["ubg"], np.zeros(6),
            np.zeros((chain_module.MAX_PATCHES, 3)), np.zeros(3),
            unpack_parameters(rec.parameters)["sole_heights"]]
    subset_first = chain_module.subset_first_function((sub, chain_module.SUBSET_ROWS), a2,
                                                      cert)
    outs = [np.asarray(chain_module.retry_function(a2, cert, heights, f)(y, *rest)).ravel()
            for f in (None, subset_first)]
    full, through = outs
    # the subset solve from the stalled point is itself certified, so the retry keeps it
    k, head = chain_module.SUBSET_ROWS, len(b["lbg"]) - len(SOLE_PHASES)
    rows = ca.Function("rows", [a2.problem["x"], a2.problem["p"]], [a2.problem["g"][head:]])
    select = np.asarray(chain_module.least_slack_selection(k)(
        rows(y[:6], rec.parameters) - b["lbg"][head:]))
    alone = sub(x0=y[:6], p=np.r_[rec.parameters, select.ravel(order="F")], lbx=b["lbx"],
                ubx=b["ubx"], lbg=np.r_[b["lbg"][:head], np.zeros(k)],
                ubg=np.r_[b["ubg"][:head], np.full(k, np.inf)])
    lam = np.asarray(alone["lam_g"]).ravel()
    assert certify(cert, {"x": alone["x"], "lam_x": alone["lam_x"],
                          "lam_g": np.r_[lam[:head], select.T @ lam[head:]]}, args,
                   dual_tol=1e-8, complementarity_tol=1e-6)[0]
    np.testing.assert_allclose(np.asarray(alone["x"]).ravel(), through[:6], rtol=0, atol=1e-12)
    np.testing.assert_allclose(through[:6], full[:6], rtol=0, atol=1e-12)
    x, lam_x, lam_g = through[:6], through[6:12], through[12:12 + len(b["lbg"])]
    ok, status = certify(cert, {"x": x, "lam_x": lam_x, "lam_g": lam_g}, args, dual_tol=1e-8,
                         complementarity_tol=1e-6)
    assert ok, status


def test_least_slack_selection_picks_the_least_slack_rows():
    """The selection matrix's rows are the k smallest slacks in order, the first of equal
    ones (numpy's stable argsort), one 1 per row."""
    k = chain_module.SUBSET_ROWS
    fn = chain_module.least_slack_selection(k)
    rng = np.random.default_rng(5)
    for trial in range(20):
        slack = rng.uniform(-0.01, 0.2, 24)
        if trial % 2:
            slack[[3, 17]] = slack.min() - 0.001  # a tie at the least
        got = np.asarray(fn(slack))
        want = np.zeros((k, 24))
        want[np.arange(k), np.argsort(slack, kind="stable")[:k]] = 1.0
        np.testing.assert_array_equal(got, want)


def test_packed_parameters_are_algorithm2s(setup):
    """The chained path's parameter vector of a step is Algorithm2.parameters' (the records'
    own, packed by nominal._run) for the nominal's steps after the first."""
    problem, biped, nominal = setup
    patches = chain_module.ground_patches(nominal.ground)
    for i in range(1, len(nominal.steps)):
        prev, rec = nominal.steps[i - 1], nominal.steps[i]
        p, *_ = chain_run._pack_step(nominal.plan, i, biped, problem.trajectory,
                                     nominal.com_offset, np.array(prev.stance_ankle),
                                     prev.post_swing_velocity, None, patches)
        np.testing.assert_array_equal(p[:-24], rec.parameters[:-24])


@needs_cc
def test_supervisor_with_chains_walks_as_step_by_step(setup, monkeypatch):
    """The Section 7.3 push walk with the chains as the loop's Algorithm 2 (kept as given by
    the re-planning path, whose re-plans then run through them) is the walk with the same
    generated solvers step by step: the same re-plan, the same joint trajectory to 1e-9."""
    import sys

    from phasewalk.sim.walk import Solvers, run_walk

    problem, biped, _ = setup
    chained = chain_module.chained_algorithm2(biped)
    regen = sys.modules["phasewalk.trajectory.regeneration"]
    calls: list[int] = []
    original = regen.run_chained

    def counted(*args, **kwargs):
        calls.append(1)
        return original(*args, **kwargs)

    monkeypatch.setattr(regen, "run_chained", counted)
    walks = []
    for a2 in (dict(chained.solvers), chained):
        walks.append(run_walk(problem, biped=biped, solvers=Solvers(algorithm2=a2)))
        assert bool(calls) == (a2 is chained)  # the warm-up and the re-plan: chained
    a, b = (w.result for w in walks)
    assert a.outcome.completed and b.outcome.completed
    assert len(walks[0].replans) == len(walks[1].replans) == 1
    assert np.asarray(a.q).shape == np.asarray(b.q).shape
    np.testing.assert_allclose(np.asarray(b.q), np.asarray(a.q), rtol=0, atol=1e-9)


@needs_cc
def test_buffered_chain_call_equals_the_plain_call(setup, monkeypatch):
    """A generated chain called through its one-call buffer (chain_run._call) gives the plain
    call's outputs bit for bit on the chained re-plan's own inputs (both chain lengths), and
    leaves the function's work memory free for plain calls after it."""
    problem, biped, nominal = setup
    chained = chain_module.chained_algorithm2(biped)
    r = problem.replanning
    solver = ReplanSolver(r.horizon, r.strategy, problem.planner.gravity)
    s3 = next(s for s in nominal.plan.steps if s.index == 3)
    t = s3.t_start + 0.5 * s3.duration
    p, dp, _ = nominal.step_reference(3, t)
    start = np.r_[p[0:3] + nominal.com_offset, dp[0:3] + [0.2, 0.0, 0.0]]
    res = solver.solve(nominal.plan, problem.planner, r, t, start, step=3, swing_foot=p[6:9])
    seen, buffered = [], chain_run._call

    def recorded(fn, x):
        seen.append((fn, x.copy()))
        return buffered(fn, x)

    monkeypatch.setattr(chain_run, "_call", recorded)
    complete(regenerate(nominal, res.plan, biped, from_step=3, solver=chained, steps=2), biped,
             solver=chained, previous=nominal)
    assert len(seen) == 2 and seen[0][0].nnz_in(0) != seen[1][0].nnz_in(0)  # 2 and 3 steps
    for fn, x in seen:
        plain = np.asarray(fn(x)).ravel()
        out = buffered(fn, x)
        assert out.shape == plain.shape and np.array_equal(out, plain)
        assert np.array_equal(np.asarray(fn(x)).ravel(), plain)  # a plain call after it
    lengths: list[int] = []
    assert np.array_equal(buffered(lambda x: lengths.append(x.size) or x[::-1], np.arange(3.0)),
                          [2.0, 1.0, 0.0]) and lengths == [3]  # other callables: as called


@needs_cc
def test_chain_inputs_are_written_in_place_as_the_named_entries(setup, monkeypatch):
    """The chained re-plan's input vector, written in the chain's kept buffer step by step,
    is element for element the concatenation of each step's named entries in
    ``STEP_INPUTS`` order (θ_k as its ``STEP_REFERENCE`` entries: window, CoM start, ω, foot,
    surface, δ, unread curves zero) and the tail, built here independently of the packer;
    the next re-plan reuses the buffer (none of its old entries left over: its own
    references) and a tail of the wrong size is refused naming it."""
    from phasewalk.exceptions import ProblemError
    from phasewalk.packing import entries

    problem, biped, nominal = setup
    chained = chain_module.chained_algorithm2(biped)
    r = problem.replanning
    solver = ReplanSolver(r.horizon, r.strategy, problem.planner.gravity)
    s3 = next(s for s in nominal.plan.steps if s.index == 3)
    seen, buffered = [], chain_run._call

    def recorded(fn, x):
        seen.append((x, x.copy()))
        return buffered(fn, x)

    monkeypatch.setattr(chain_run, "_call", recorded)
    settings = problem.trajectory
    for mag, phase in ((0.2, 0.5), (0.3, 0.7)):
        t = s3.t_start + phase * s3.duration
        p, dp, _ = nominal.step_reference(3, t)
        start = np.r_[p[0:3] + nominal.com_offset, dp[0:3] + [mag, 0.0, 0.0]]
        res = solver.solve(nominal.plan, problem.planner, r, t, start, step=3,
                           swing_foot=p[6:9])
        seen.clear()
        regenerate(nominal, res.plan, biped, from_step=3, solver=chained, steps=2)
        (buf, x), = seen
        patches, tail = chained.tail(nominal.ground, settings, biped.foot.length)
        lift, lift_v = p[6:9], dp[6:9]
        parts = []
        for j in (0, 1):
            s = res.plan.steps[j]
            step_lift = lift if j == 0 else np.array(res.plan.steps[0].foot)
            partial = (nominal.record(2).t_end, float(nominal.record(2).stance_ankle[2])) \
                if j == 0 else None
            pj, sole, _, _, _, tp = chain_run._pack_step(
                res.plan, j, biped, settings, nominal.com_offset, step_lift,
                lift_v if j == 0 else np.zeros(3), partial, patches)
            old = nominal.record(s.index)
            guess = np.r_[old.touchdown_velocity, old.swing_control[2, 2:5]]
            xs = s.start_state
            theta = np.r_[s.t_start, s.t_end, s.t_start + tp, xs[0], xs[1], xs[3], xs[4],
                          s.omega, s.foot, s.surface, nominal.com_offset,
                          np.zeros(layout_size(chain_module.CURVES))]
            # the chunk's trunk start and rates for both (the chain reads the first step's)
            parts += [pj, guess, guess[:3], sole, theta, p[3:6], dp[3:6], [tp], [1.0]]
        want = np.concatenate([*map(np.ravel, parts), tail])
        assert x.shape == want.shape
        np.testing.assert_array_equal(x, want)
        assert np.array_equal(x[entries(chain_module.STEP_INPUTS, "at_old")], [1.0])
        if mag == 0.2:
            first_buffer = buf
    assert buf is first_buffer  # one kept buffer per chain length
    with pytest.raises(ProblemError, match="chain tail inputs.*must have"):
        chained.inputs(2, tail[:-1])


def test_row_subset_first_solve_is_the_full_solve(setup):
    """The chains' default first solve (the ``LEAST_SLACK_ROWS`` rows of least slack among
    all 43, ``row_subset_problem``) of the re-planned step and the next of three pushes, from
    the old solutions (symbolic sqpmethod, the generated solver's options): each is the full
    NLP's solve from the same start (to 2e-12; measured 4e-13 on the bench's 32 such solves),
    passes the full KKT certificate, and is the subset NLP solved with the rows and bounds
    picked here in numpy (the k least min(g − lbg, ubg − g) at the start, each row's own
    lbg, ubg: so the selected rows keep their own bounds, two-sided or not)."""
    import casadi as ca

    from phasewalk.codegen import algorithm2_sqp_options
    from phasewalk.kkt import certify, nlp_certificate
    from phasewalk.trajectory import Algorithm2, algorithm2
    from phasewalk.trajectory.regeneration import _guesses

    problem, biped, nominal = setup
    opts = algorithm2_sqp_options()
    k = chain_module.LEAST_SLACK_ROWS
    r = problem.replanning
    replan = ReplanSolver(r.horizon, r.strategy, problem.planner.gravity)
    s3 = next(s for s in nominal.plan.steps if s.index == 3)
    b = Algorithm2.bounds(problem.trajectory)
    solvers = {}
    checked = 0
    for mag, phase in ((0.15, 0.3), (0.25, 0.7), (0.3, 0.5)):
        t = s3.t_start + phase * s3.duration
        p, dp, _ = nominal.step_reference(3, t)
        start = np.r_[p[0:3] + nominal.com_offset, dp[0:3] + [mag, 0.0, 0.0]]
        res = replan.solve(nominal.plan, problem.planner, r, t, start, step=3,
                           swing_foot=p[6:9])
        first = regenerate(nominal, res.plan, biped, from_step=3, steps=2)
        for rec in first.steps[-2:]:
            if rec.stance not in solvers:
                a2 = algorithm2(biped, rec.stance, "sqpmethod", opts)
                sub = ca.nlpsol("rows", "sqpmethod",
                                chain_solve.row_subset_problem(a2.problem, k), opts)
                cert = nlp_certificate(a2.problem, "kkt")
                g = ca.Function("g", [a2.problem["x"], a2.problem["p"]], [a2.problem["g"]])
                solvers[rec.stance] = (a2, sub, cert, g, chain_module.subset_first_function(
                    (sub, k), a2, cert))
            a2, sub, cert, g, subset_first = solvers[rec.stance]
            x0, prm = _guesses(nominal)[rec.index], rec.parameters
            y = np.asarray(subset_first(x0, prm, b["lbx"], b["ubx"], b["lbg"], b["ubg"], 1)
                           ).ravel()
            x, lam_x, lam_g = y[:6], y[6:12], y[12:]
            full = a2.solver(x0=x0, p=prm, **b)
            np.testing.assert_allclose(x, np.asarray(full["x"]).ravel(), rtol=0, atol=2e-12)
            args = {"p": prm, **b}
            assert certify(cert, {"x": x, "lam_x": lam_x, "lam_g": lam_g}, args,
                           dual_tol=1e-8, complementarity_tol=1e-6)[0]
            g0 = np.asarray(g(x0, prm)).ravel()
            rows = np.argsort(np.minimum(g0 - b["lbg"], b["ubg"] - g0), kind="stable")[:k]
            select = np.zeros((k, len(g0)))
            select[np.arange(k), rows] = 1.0
            alone = sub(x0=x0, p=np.r_[prm, select.ravel(order="F")], lbx=b["lbx"],
                        ubx=b["ubx"], lbg=b["lbg"][rows], ubg=b["ubg"][rows])
            np.testing.assert_array_equal(np.asarray(alone["x"]).ravel(), x)
            np.testing.assert_array_equal(lam_g, select.T @ np.asarray(alone["lam_g"]).ravel())
            checked += 1
    assert checked == 6


@needs_cc
def test_rejected_subset_point_solves_again_from_itself(setup, monkeypatch):
    """The bench's push whose step 4 fails its first 6-row point (+0.25 m/s at 30 % of step 3,
    the bench's generated re-plan solver: a dropped sole row violated there): the
    subset-first solve then solves the subset NLP once more from that point, with the rows
    of least slack there (here picked in numpy), and that point is certified and is the
    step-by-step path's (``Algorithm2.solve``: the full NLP from the old solution, which
    stalls, and its restart) to 1e-12 (measured 2e-16), without the full NLP from x0 in
    between (symbolic sqpmethod, on the chain's own inputs of the step)."""
    import casadi as ca

    from phasewalk.bench.replan import _generated
    from phasewalk.codegen import algorithm2_sqp_options
    from phasewalk.kkt import certify, nlp_certificate
    from phasewalk.packing import unpack
    from phasewalk.trajectory import Algorithm2, algorithm2
    from phasewalk.trajectory.algorithm2_nlp import EVALUATION, parameter_entries

    problem, biped, nominal = setup
    opts = algorithm2_sqp_options()
    k = chain_module.LEAST_SLACK_ROWS
    r = problem.replanning
    replan = ReplanSolver(r.horizon, r.strategy, problem.planner.gravity,
                          _generated(problem, biped).replan)
    s3 = next(s for s in nominal.plan.steps if s.index == 3)
    t = s3.t_start + 0.3 * s3.duration
    p, dp, _ = nominal.step_reference(3, t)
    start = np.r_[p[0:3] + nominal.com_offset, dp[0:3] + [0.25, 0.0, 0.0]]
    res = replan.solve(nominal.plan, problem.planner, r, t, start, step=3, swing_foot=p[6:9])
    chained = chain_module.chained_algorithm2(biped)
    seen, buffered = [], chain_run._call

    def recorded(fn, x):
        out = buffered(fn, x)
        seen.append((x.copy(), out))
        return out

    monkeypatch.setattr(chain_run, "_call", recorded)
    regenerate(nominal, res.plan, biped, from_step=3, solver=chained, steps=2)
    (inputs, outputs), = seen
    # step 4's x0 and p as the chain forms them: step 3's lift-off velocity, the heights of
    # the old touchdown velocity
    step = unpack(chain_module.STEP_INPUTS, inputs, chain_module._N_STEP)
    tail = unpack(chain_module.TAIL_INPUTS, inputs, 2 * chain_module._N_STEP)
    ev3 = unpack(EVALUATION, unpack(chain_module.STEP_OUTPUTS, outputs)["evaluation"])
    lift_v = ev3["post_velocity"][6:9]
    prm, sole, x0 = step["p"].copy(), step["sole"].copy(), step["x0"].copy()
    prm[parameter_entries("lift_off_velocity")], sole[2] = lift_v, lift_v[0]
    prm[parameter_entries("sole_heights")] = np.asarray(chain_module.sole_heights_function()(
        step["v0"][0], sole, tail["patches"].reshape((-1, 3), order="F"), tail["consts"])
    ).ravel()
    stance = res.plan.steps[1].stance
    a2 = algorithm2(biped, stance, "sqpmethod", opts)
    sub = ca.nlpsol("rows", "sqpmethod", chain_solve.row_subset_problem(a2.problem, k), opts)
    cert = nlp_certificate(a2.problem, "kkt")
    g = ca.Function("g", [a2.problem["x"], a2.problem["p"]], [a2.problem["g"]])
    b = Algorithm2.bounds(problem.trajectory)
    args = {"p": prm, **b}

    def subset_from(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        g0 = np.asarray(g(x, prm)).ravel()
        rows = np.argsort(np.minimum(g0 - b["lbg"], b["ubg"] - g0), kind="stable")[:k]
        select = np.zeros((k, len(g0)))
        select[np.arange(k), rows] = 1.0
        out = sub(x0=x, p=np.r_[prm, select.ravel(order="F")], lbx=b["lbx"], ubx=b["ubx"],
                  lbg=b["lbg"][rows], ubg=b["ubg"][rows])
        return (np.asarray(out["x"]).ravel(), np.asarray(out["lam_x"]).ravel(),
                select.T @ np.asarray(out["lam_g"]).ravel())

    x1, lx1, lg1 = subset_from(x0)
    assert not certify(cert, {"x": x1, "lam_x": lx1, "lam_g": lg1}, args, dual_tol=1e-8,
                       complementarity_tol=1e-6)[0]  # the first point is rejected
    x2, lx2, lg2 = subset_from(x1)
    y = np.asarray(chain_module.subset_first_function((sub, k), a2, cert)(
        x0, prm, b["lbx"], b["ubx"], b["lbg"], b["ubg"], 1)).ravel()
    np.testing.assert_array_equal(y, np.r_[x2, lx2, lg2])
    assert certify(cert, {"x": y[:6], "lam_x": y[6:12], "lam_g": y[12:]}, args,
                   dual_tol=1e-8, complementarity_tol=1e-6)[0]
    step_by_step, _ = a2.solve(prm, problem.trajectory, x0, step=4)
    np.testing.assert_allclose(y[:3], step_by_step.touchdown_velocity, rtol=0, atol=1e-12)
    np.testing.assert_allclose(y[3:6], step_by_step.heights, rtol=0, atol=1e-12)


def test_first_solve_choices_are_explicit():
    """first_solve_problem: each FirstSolve its own subset problem and default k (all rows:
    the LEAST_SLACK_ROWS of least slack; the session-6 sole rows: SUBSET_ROWS), the full NLP
    none; a k out of range, or one with the full NLP, raises ProblemError naming it."""
    from phasewalk.exceptions import ProblemError
    from phasewalk.trajectory.algorithm2_nlp import N_G, sole_subset_problem

    FirstSolve = chain_module.FirstSolve
    assert chain_solve.first_solve_problem(FirstSolve.ALL_ROWS) == (
        chain_solve.row_subset_problem, chain_module.LEAST_SLACK_ROWS)
    assert chain_solve.first_solve_problem(FirstSolve.SOLE_ROWS) == (
        sole_subset_problem, chain_module.SUBSET_ROWS)
    assert chain_solve.first_solve_problem(FirstSolve.SOLE_ROWS, 5) == (sole_subset_problem, 5)
    assert chain_solve.first_solve_problem(FirstSolve.FULL) is None
    for first, rows in ((FirstSolve.FULL, 3), (FirstSolve.SOLE_ROWS, 25),
                        (FirstSolve.ALL_ROWS, N_G + 1), (FirstSolve.ALL_ROWS, 0)):
        with pytest.raises(ProblemError) as e:
            chain_solve.first_solve_problem(first, rows)
        assert e.value.field == "chained_algorithm2 rows" and e.value.value == rows


def test_a_subset_solver_of_another_size_is_a_problem_error(setup):
    """subset_first_function refuses a subset solver whose p does not hold k selection rows
    of the sole rows or of all rows (ProblemError naming "subset solver p", its size and
    both allowed ones) and builds from one that does."""
    import casadi as ca

    from phasewalk.codegen import algorithm2_sqp_options
    from phasewalk.exceptions import ProblemError
    from phasewalk.kkt import nlp_certificate
    from phasewalk.trajectory import algorithm2
    from phasewalk.trajectory.algorithm2_nlp import N_G, N_PARAMETERS, SOLE_PHASES

    _, biped, _ = setup
    opts = algorithm2_sqp_options()
    a2 = algorithm2(biped, Stance.LEFT, "sqpmethod", opts)
    cert = nlp_certificate(a2.problem, "kkt")
    sub = ca.nlpsol("subset", "sqpmethod", chain_solve.row_subset_problem(a2.problem, 2), opts)
    with pytest.raises(ProblemError) as e:
        chain_solve.subset_first_function((sub, 3), a2, cert)
    assert e.value.field == "subset solver p" and e.value.value == N_PARAMETERS + 2 * N_G
    assert str(N_PARAMETERS + 3 * len(SOLE_PHASES)) in e.value.allowed
    assert str(N_PARAMETERS + 3 * N_G) in e.value.allowed
    fn = chain_solve.subset_first_function((sub, 2), a2, cert)
    assert fn.name() == "subset_first_left"
