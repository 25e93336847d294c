"""Benchmark of re-planning after a push (problems/push_recovery.toml), and the loop's ticks.

Rows, each measured beside its baseline in the same run:

* the automaton's classification (every control tick);
* the H = 1 and H = 3 keyframe NLPs (:class:`~phasewalk.planner.ReplanSolver`, warm and cold,
  plus building the Plan) beside Algorithm 1;
* detection → references, on the path the run-time supervisor takes
  (:meth:`phasewalk.sim.walk.Replanner`: the NLP from a cold start, the plan, Algorithm 2 for the
  re-planned step and the next, their ``StepReference``), over a set of pushes of step 3
  (+x 0.15–0.3 m/s at 30–90 % of the step), with the generated solvers beside IPOPT, after one
  untimed event (the supervisor's warm-up before its loop); and the rest of the horizon
  (:func:`~phasewalk.trajectory.complete`) after it;
* detection -> adopted references with the candidates and the adoption check (the default
  supervisor, ``replanning.adoption = "predicted"``: candidates built, ranked by the reduced
  model, checked best first until one passes), over lateral and sagittal pushes of step 3 fed
  to a :class:`~phasewalk.sim.walk.Replanner` tick by tick, Algorithm 2 through the generated
  chains (:mod:`phasewalk.trajectory.chain`), beside the single re-plan above and the same
  supervisor with Algorithm 2 step by step (measured in the same run); and on the same pushes
  the judged jumps' one prediction of the plan in effect (those R still admits:
  ``Replanner.judges``, on the re-planning path, not in the supervisor's per-tick time) beside
  the single re-plan (:mod:`phasewalk.bench.replan_adoption`);
* the same detection → references through the generated chains (one generated call for the
  re-planned step and the next, :mod:`phasewalk.trajectory.chain`) and IPOPT over compiled
  callbacks (:mod:`phasewalk.codegen_ipopt`, with the re-plan options, and chained), beside the
  step-by-step paths of the same run (:mod:`phasewalk.bench.replan_chained`);
* the re-plan NLP and its plan alone, the generated solver through a one-call buffer beside
  the same solver with DM arguments, same pushes (:mod:`phasewalk.bench.replan_call`);
* the control tick in the loop: the controller's and the supervisor's time per tick over the
  Section 7.3 walk with its re-plan, the default controller (the one-call generated tick where
  a C compiler exists) beside generated 24-variable QP data + ProxSuite, the cyclic garbage
  collector paused as in ``run_walk``, as wall time and as the thread's CPU time (the
  machine's other processes preempt a wall-clock tick; CPU time does not count that), and
  beside them the machine's share: the walk's first tick call replayed after every tick of a
  third run of the walk (a fixed computation in the same loop), with how many of its slow
  samples the OS switched the thread out during (on this virtual machine an involuntary switch,
  an interrupt or the hypervisor can put 100–200 µs into a sample's thread CPU time too)
  (:mod:`phasewalk.bench.replan_loop`).

The generated solvers are compiled once into the user's cache (``bench.codegen.cached_library``).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping

import casadi as ca
import numpy as np

from phasewalk.bench.core import Row, Timing, time_call
from phasewalk.bundled import bundled_problem
from phasewalk.model import Biped, load_biped
from phasewalk.planner import ReplanSolver, plan, pushed_state
from phasewalk.planner.automaton import Automaton, classifier
from phasewalk.problem import Problem, Stance, load_problem
from phasewalk.sim.prospects import predict
from phasewalk.sim.reference import StepReference
from phasewalk.sim.walk import FIRST_STEPS, Solvers
from phasewalk.trajectory import NominalTrajectory, algorithm2, complete, generate, regenerate
from phasewalk.trajectory.algorithm2_solver import Algorithm2

__all__ = ["suite"]

_PROBLEM = "push_recovery.toml"
_PUSHES = [(mag, phase) for mag in (0.15, 0.2, 0.25, 0.3) for phase in (0.3, 0.5, 0.7, 0.9)]


def _generated(problem: Problem, biped: Biped) -> Solvers | None:
    """The loop's generated twins (None without a C compiler)."""
    from phasewalk.bench.codegen import cached_library
    from phasewalk.codegen import CodegenError, c_compiler, pipeline_functions

    if c_compiler() is None:
        return None
    sym = pipeline_functions(problem, biped)
    try:
        lib = cached_library([*sym.algorithm2.values(), sym.replan, *sym.qp_data.values()],
                             "phasewalk_replan")
    except CodegenError:
        return None
    return Solvers(lib.load(sym.replan.name()),
                   {s: lib.load(f.name()) for s, f in sym.algorithm2.items()},
                   {s: lib.load(f.name()) for s, f in sym.qp_data.items()})


def _events(problem: Problem, nominal: NominalTrajectory) -> list[tuple[float, np.ndarray]]:
    """(t, nominal CoM + jump) of the push set in step 3."""
    out = []
    s3 = next(s for s in nominal.plan.steps if s.index == 3)
    for mag, phase in _PUSHES:
        t = s3.t_start + phase * s3.duration
        p, dp, _ = nominal.step_reference(3, t)
        out.append((t, np.r_[p[0:3] + nominal.com_offset, dp[0:3] + [mag, 0.0, 0.0]]))
    return out


def _replan_samples(problem: Problem, biped: Biped, nominal: NominalTrajectory,
                    solvers: Solvers, rounds: int, adoption: bool = False,
                    a2_solver: Mapping[Stance, Algorithm2] | None = None
                    ) -> dict[str, list[float]]:
    """Wall and thread CPU times [s] of detection → first references (``first``,
    ``first_cpu``) and of the rest of the horizon (``rest``, ``rest_cpu``). With
    ``adoption`` the first part is the supervisor's with the adoption check (H + 3 steps
    regenerated, four predictions from the measured state). ``a2_solver``: Algorithm 2 per
    stance instead of ``solvers.algorithm2``'s (e.g. the generated chains)."""
    r = problem.replanning
    old_ref = StepReference(nominal, nominal.plan)
    s3 = next(s for s in nominal.plan.steps if s.index == 3)
    n_first = r.horizon + 3 if adoption else FIRST_STEPS
    a2 = a2_solver if a2_solver is not None else {  # as the Replanner
        st: algorithm2(biped, st, solvers.algorithm2) for st in Stance}
    # built once, as the Replanner's; each event a cold solve (forget: no warm start)
    solver = ReplanSolver(r.horizon, r.strategy, problem.planner.gravity, solvers.replan)
    out: dict[str, list[float]] = {k: [] for k in ("first", "rest", "first_cpu", "rest_cpu")}
    # One untimed event first: the supervisor runs this path once before its loop starts
    # (ReplanPath.warm_up), so its first re-plan does not pay for first calls either.
    events = _events(problem, nominal)
    for i, (t, start) in enumerate([events[0], *events * rounds]):
        p_ref, dp_ref, _ = nominal.step_reference(3, t)
        swing = p_ref[6:9]
        q, v = biped.solve_inverse_kinematics(s3.stance, p_ref, dp_ref, np.asarray(s3.foot))
        v = v.copy()
        v[0:3] += start[3:6] - dp_ref[0:3]
        t0, c0 = time.perf_counter(), time.thread_time()
        try:  # the Replanner's path (sim/replan_path.py, ReplanPath.replan)
            solver.forget()
            res = solver.solve(nominal.plan, problem.planner, r, t, start, step=3,
                               swing_foot=swing)
            first = regenerate(nominal, res.plan, biped, from_step=3, solver=a2,
                               steps=n_first)
            new_ref = StepReference(first, res.plan)
            if adoption:  # as ReplanPath._adopt
                args = (3, t, q, v, r.horizon + 2, nominal.com_offset)
                for pl, ref in ((nominal.plan, old_ref), (res.plan, new_ref)):
                    predict(biped, problem.control, pl, ref, *args)
                    predict(biped, problem.control, pl, ref, *args, rollout=False,
                            error=False)
            t1, c1 = time.perf_counter(), time.thread_time()
            full = complete(first, biped, solver=a2, previous=nominal)
            StepReference(full, res.plan)
            t2, c2 = time.perf_counter(), time.thread_time()
        except Exception:  # noqa: BLE001 - an infeasible re-plan is not a latency sample
            continue
        if i == 0:
            continue
        for key, v in (("first", t1 - t0), ("rest", t2 - t1), ("first_cpu", c1 - c0),
                       ("rest_cpu", c2 - c1)):
            out[key].append(v)
    return out


def suite(quick: bool) -> list[Row]:
    """Time the re-planning NLPs, detection → references and the loop's ticks.

    Args:
        quick: Fewer repeats (for CI smoke runs).
    """
    from phasewalk.bench.replan_adoption import adoption_rows
    from phasewalk.bench.replan_call import nlp_call_rows
    from phasewalk.bench.replan_chained import chained_rows, ipopt_rows
    from phasewalk.bench.replan_loop import loop_rows

    problem = load_problem(bundled_problem(_PROBLEM))
    biped = load_biped(problem.urdf_path())
    nominal_plan = plan(problem)
    t, state = pushed_state(nominal_plan, problem.push)
    repeats = 5 if quick else 30
    one = problem.replanning
    three = dataclasses.replace(one, horizon=3)
    g = problem.planner.gravity
    r = problem.replanning
    s1, s3 = ReplanSolver(1, one.strategy, g), ReplanSolver(3, one.strategy, g)
    warm = time_call(lambda: s1.solve(nominal_plan, problem.planner, one, t, state),
                     repeats=repeats)
    cold = time_call(lambda: s1.solve(nominal_plan, problem.planner, one, t, state,
                                      warm_start=False), repeats=repeats)
    nominal_t = time_call(lambda: plan(problem), repeats=repeats)
    warm3 = time_call(lambda: s3.solve(nominal_plan, problem.planner, three, t, state),
                      repeats=repeats)
    auto = Automaton.from_plan(nominal_plan, problem.robustness)
    fn, table = classifier(len(auto.domains)), auto.table
    rb = problem.robustness
    u_max = rb.tau_max / (nominal_plan.mass * nominal_plan.gravity)
    classify = time_call(lambda: auto.classify(t, state), repeats=repeats, number=200)
    direct = time_call(lambda: fn(t, ca.DM(state), table, rb.epsilon, u_max, rb.recovery_phase,
                                  auto.w_max), repeats=repeats, number=200)
    rows = [
        Row("automaton classification of a CoM state (every control tick)", classify,
            "classifier Function called with DM inputs", direct, "< 50 µs", 5e-5),
        Row("re-plan after push, H = 1 keyframe (IPOPT warm start + Plan)", warm,
            "same NLP, cold start", cold, "< 20 ms", 0.02),
        Row("re-plan after push, H = 1 keyframe (IPOPT warm start + Plan)", warm,
            "nominal Algorithm 1 plan", nominal_t, "< 20 ms", 0.02),
        Row("re-plan after push, H = 3 keyframe (IPOPT warm start + Plan)", warm3,
            "H = 1 re-plan", warm),
    ]
    ipopt = Solvers()
    nominal = generate(nominal_plan, biped, problem.trajectory)
    rounds = 1 if quick else 6
    ip = _replan_samples(problem, biped, nominal, ipopt, rounds)
    gen = _generated(problem, biped)
    n = len(_PUSHES)
    both = "median <= 2 ms, p99 <= 5 ms"

    def samples(solvers: Solvers, **named: object) -> dict[str, list[float]]:
        return _replan_samples(problem, biped, nominal, solvers, rounds, **named)  # type: ignore[arg-type]

    def total(d: dict[str, list[float]], cpu: str = "") -> Timing:
        return Timing.of([a + b for a, b in zip(d["first" + cpu], d["rest" + cpu],
                                                 strict=True)])

    if gen is not None:
        g = _replan_samples(problem, biped, nominal, gen, rounds)
        first = (f"detection -> references of the re-planned step and the next, generated "
                 f"sqpmethod (NLP + plan + Algorithm 2 x {FIRST_STEPS}; {n} pushes of step 3)")
        rows += [
            Row(first + ", wall", Timing.of(g["first"]), "IPOPT, same path, wall",
                Timing.of(ip["first"]), both, 2e-3, 5e-3),
            Row(first + ", thread CPU", Timing.of(g["first_cpu"]), "IPOPT, thread CPU",
                Timing.of(ip["first_cpu"]), both, 2e-3, 5e-3),
            Row("detection -> references of the whole horizon (5 steps), generated, wall",
                total(g), "IPOPT, wall", total(ip), "<= 10 ms", 10e-3),
            Row("detection -> references of the whole horizon (5 steps), generated, thread CPU",
                total(g, "_cpu"), "IPOPT, thread CPU", total(ip, "_cpu"), "<= 10 ms", 10e-3),
            Row("rest of the horizon after the first two steps (complete), generated, wall",
                Timing.of(g["rest"]), "IPOPT, wall", Timing.of(ip["rest"])),
        ]
        ga = _replan_samples(problem, biped, nominal, gen, rounds, adoption=True)
        rows += [Row(f"detection -> first references with the adoption check (Replanner's "
                     f"default path: NLP + plan + Algorithm 2 x {r.horizon + 3} + 4 "
                     "predictions), generated, thread CPU", Timing.of(ga["first_cpu"]),
                     "without the check (2 steps)", Timing.of(g["first_cpu"]))]
        rows += nlp_call_rows(problem, nominal, gen, _events(problem, nominal), rounds)
        rows += adoption_rows(problem, biped, nominal, gen, g)
        rows += loop_rows(problem, biped, gen)
        rows += chained_rows(biped, gen, samples, g, ga, r.horizon)
    ip_first = f"detection -> references of the re-planned step and the next, IPOPT ({n} pushes)"
    rows += [Row(ip_first + ", wall", Timing.of(ip["first"]), "", None, "<= 10 ms", 10e-3),
             Row(ip_first + ", thread CPU", Timing.of(ip["first_cpu"]), "", None, "<= 10 ms",
                 10e-3)]
    rows += ipopt_rows(biped, ipopt, samples, ip)
    return rows
