"""``phasewalk bench`` suite of the generated C twins beside their symbolic originals.

One library holds every Function timed here (M, h, stance Jacobian, QP data per stance,
Algorithm 2 per stance, the H = 1 and H = 3 re-plan NLPs); it is compiled once and cached under
the user's cache folder keyed by the SHA-256 of its C source (``$XDG_CACHE_HOME`` or
``~/.cache``, ``phasewalk/codegen``), so only the first run pays the ~30 s -O3 compile.

Rows: dynamics from Python, generated vs symbolic vs Pinocchio numerics; a control tick
(generated QP data + warm ProxSuite) vs the closed-form law in numpy and vs the same QP through
CasADi's ``qpoases`` plugin; Algorithm 2 per step on the uneven plan, generated vs IPOPT; the
H = 1 and H = 3 re-plans after the Section 7.3 push, generated vs IPOPT; and the simulator's
wall time per simulated second on the uneven scenario, generated vs symbolic Functions.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import statistics
import time
from collections.abc import Callable, Iterator

import casadi as ca
import numpy as np
import pinocchio as pin

from phasewalk.bench.core import Row, Timing, time_call
from phasewalk.bundled import bundled_problem
from phasewalk.codegen import (  # cached_library: re-exported (its home is phasewalk.codegen)
    GeneratedLibrary,
    cached_library,
    pipeline_functions,
)
from phasewalk.control import Controller, PinocchioTerms, closed_form_law, gain_vector
from phasewalk.control.qp import TorqueQP
from phasewalk.model import Biped, BipedFrame, load_biped
from phasewalk.planner import ReplanSolver, plan, pushed_state, replan_solver
from phasewalk.problem import Problem, ReplanStrategy, Stance, load_problem
from phasewalk.sim import simulate
from phasewalk.sim.reference import StepReference
from phasewalk.trajectory import algorithm2, generate

__all__ = ["cached_library", "suite"]


def _timing(samples: list[float]) -> Timing:
    samples = [float(v) for v in samples]  # numpy scalars would leak into the JSON
    q = statistics.quantiles(samples, n=4) if len(samples) >= 2 else [samples[0]] * 3
    return Timing(statistics.median(samples), q[0], q[2], len(samples))

def _dynamics_rows(biped: Biped, lib: GeneratedLibrary, repeats: int, number: int
                   ) -> list[Row]:
    rng = np.random.default_rng(0)
    q = np.concatenate([rng.uniform(-0.3, 0.3, 6), [0.1, -0.4, 0.8, -0.1, 0.2, 0.5]])
    v = rng.uniform(-1.0, 1.0, 12)
    q_dm, v_dm = ca.DM(q), ca.DM(v)
    model, data = biped.model, biped.model.createData()
    fid = biped.frame_id(BipedFrame.ankle(Stance.LEFT))

    def pin_jacobian() -> np.ndarray:
        pin.computeJointJacobians(model, data, q)
        return pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)

    jac = biped.stance_constraint(Stance.LEFT)
    cases: list[tuple[str, ca.Function, tuple[ca.DM, ...], str, Callable[[], object]]] = [
        ("M(q)", biped.mass_matrix(), (q_dm,), "pin.crba", lambda: pin.crba(model, data, q)),
        ("h(q, v)", biped.nonlinear_effects(), (q_dm, v_dm), "pin.nonLinearEffects",
         lambda: pin.nonLinearEffects(model, data, q, v)),
        ("stance Jacobian J_p, J̇_p v, J_ω", jac, (q_dm, v_dm),
         "pin.computeJointJacobians + getFrameJacobian", pin_jacobian)]
    rows = []
    for figure, sym, args, pin_name, pin_call in cases:
        gen = lib.load(sym.name())
        t_gen = time_call(lambda g=gen, a=args: g(*a), repeats=repeats, number=number)
        t_sym = time_call(lambda s=sym, a=args: s(*a), repeats=repeats, number=number)
        t_pin = time_call(pin_call, repeats=repeats, number=number)
        rows.append(Row(f"{figure}, generated C from Python", t_gen,
                        "symbolic casadi.Function", t_sym))
        rows.append(Row(f"{figure}, generated C from Python", t_gen, pin_name, t_pin))
    return rows

@contextlib.contextmanager
def _quiet_stdout() -> Iterator[None]:
    """Silence file descriptor 1 (qpOASES prints its licence banner from C on first use)."""
    import sys

    sys.stdout.flush()
    saved = os.dup(1)
    with open(os.devnull, "w", encoding="utf-8") as null:
        os.dup2(null.fileno(), 1)
        try:
            yield
        finally:
            os.dup2(saved, 1)
            os.close(saved)


class _QpoasesTick:
    """The same tick's QP (same data Function) solved by ``ca.conic(..., "qpoases")``."""

    def __init__(self, data: ca.Function) -> None:
        n = data.size_out("H")[0]
        n_eq, n_in = data.size_out("A")[0], data.size_out("C")[0]
        self.data = data
        self.n_eq = n_eq
        self.solver = ca.conic("tick_qpoases", "qpoases",
                               {"h": ca.Sparsity.dense(n, n),
                                "a": ca.Sparsity.dense(n_eq + n_in, n)},
                               {"printLevel": "none", "error_on_fail": False})

    def __call__(self, *args: np.ndarray) -> ca.DM:
        hess, grad, a_mat, b_vec, c_mat, lower, upper = self.data(*args)[:7]
        out = self.solver(h=hess, g=grad, a=ca.vertcat(a_mat, c_mat),
                          lba=ca.vertcat(b_vec, lower), uba=ca.vertcat(b_vec, upper))
        return out["x"]

def _control_rows(problem: Problem, biped: Biped, lib: GeneratedLibrary, repeats: int
                  ) -> list[Row]:
    nominal = generate(plan(problem), biped, problem.trajectory)
    first = nominal.plan.steps[0]
    reference = StepReference(nominal, nominal.plan)
    p, dp, ddp = reference(first, first.t_start + 0.3 * first.duration)
    q, v = biped.solve_inverse_kinematics(first.stance, p, dp, np.asarray(first.foot))
    p_off = p + 0.01
    gen_data = lib.load(f"qp_data_{first.stance.value}")
    tick = TorqueQP(biped, problem.control, first.stance, data=gen_data)
    t_tick = time_call(lambda: tick.solve(q, v, p_off, dp, ddp), repeats=repeats, number=20)
    terms = PinocchioTerms(biped)
    control = problem.control
    t_closed = time_call(lambda: closed_form_law(terms(first.stance, q, v), v, p_off, dp, ddp,
                                                 control.kp, control.kd),
                         repeats=repeats, number=20)
    args = [q, v, p_off, dp, ddp, gain_vector(control.kp), gain_vector(control.kd),
            np.array([control.regularization])]
    with _quiet_stdout():
        qpoases = _QpoasesTick(gen_data)
        qpoases(*args)
    t_qpoases = time_call(lambda: qpoases(*args), repeats=repeats, number=20)
    figure = (f"control tick, uneven ({control.contact_model.value}): generated QP data + "
              "warm ProxSuite")
    return [Row(figure, t_tick, "closed-form law, numpy", t_closed, "<= 100 µs", 100e-6),
            Row(figure, t_tick, "same QP data + ca.conic qpoases (cold)", t_qpoases,
                "<= 100 µs", 100e-6)]

def _algorithm2_rows(problem: Problem, biped: Biped, lib: GeneratedLibrary, rounds: int
                     ) -> list[Row]:
    settings = problem.trajectory
    nominal = generate(plan(problem), biped, settings)
    gen, ipopt = [], []
    for _ in range(rounds):
        for rec in nominal.steps:
            x0 = np.r_[0.0, 0.0, -settings.min_touchdown_speed, rec.swing_control[2, 2:5]]
            for samples, a2 in ((gen, algorithm2(biped, rec.stance,
                                                 lib.load(f"algorithm2_{rec.stance.value}"))),
                                (ipopt, algorithm2(biped, rec.stance))):
                t0 = time.perf_counter()
                a2.solve(rec.parameters, settings, x0, step=rec.index)
                samples.append(time.perf_counter() - t0)
    t_gen, t_ip = _timing(gen), _timing(ipopt)
    target = "<= 2 ms and >= 5x IPOPT"
    return [Row(f"Algorithm 2 per step, {len(nominal.steps)}-step uneven plan: generated "
                "sqpmethod/qrqp (+ KKT check)", t_gen, "IPOPT, same NLP and x0", t_ip, target,
                min(2e-3, t_ip.median / 5.0))]

def _replan_rows(lib: GeneratedLibrary, repeats: int) -> list[Row]:
    problem = load_problem(bundled_problem("push_recovery.toml"))
    nominal = plan(problem)
    t, state = pushed_state(nominal, problem.push)
    rows = []
    for h, target in ((1, ("<= 5 ms", 5e-3)), (3, ("", None))):
        settings = dataclasses.replace(problem.replanning, horizon=h)
        gen = lib.load(f"replan_h{h}_{settings.strategy.value}")

        solvers = {name: ReplanSolver(h, settings.strategy, problem.planner.gravity, s)
                   for name, s in (("gen", gen), ("ipopt", "ipopt"))}

        def call(name: str, s: object = settings) -> object:
            return solvers[name].solve(nominal, problem.planner, s, t, state)

        call("gen")
        call("ipopt")
        t_gen = time_call(lambda: call("gen"), repeats=repeats)
        t_ip = time_call(lambda: call("ipopt"), repeats=repeats)
        rows.append(Row(f"re-plan after push, H = {h} keyframe (warm start + Plan): generated",
                        t_gen, "IPOPT, same NLP", t_ip, target[0], target[1]))
    return rows

def _sim_rows(problem: Problem, biped: Biped, lib: GeneratedLibrary, runs: int) -> list[Row]:
    sym = pipeline_functions(problem, biped)
    gen_a2 = {s: lib.load(f.name()) for s, f in sym.algorithm2.items()}
    gen_qp = {s: lib.load(f.name()) for s, f in sym.qp_data.items()}
    p = plan(problem)
    nom_sym = generate(p, biped, problem.trajectory, solver=sym.algorithm2)
    nom_gen = generate(p, biped, problem.trajectory, solver=gen_a2)
    out = {}
    for key, nominal, qp_data in (("sym", nom_sym, sym.qp_data), ("gen", nom_gen, gen_qp)):
        samples = []
        for _ in range(runs):
            controller = Controller(biped, problem.control, qp_data=qp_data)
            t0 = time.perf_counter()
            res = simulate(problem, nominal, biped=biped, controller=controller)
            samples.append((time.perf_counter() - t0) / max(res.t[-1] - res.t[0], 1e-9))
        out[key] = _timing(samples)
    return [Row(f"simulator wall time per simulated second, uneven walk ({res.t[-1]:.2f} s): "
                "generated QP data + Algorithm 2", out["gen"], "symbolic Functions", out["sym"],
                "<= 0.2 s (5x faster than real time)", 0.2)]

def suite(quick: bool) -> list[Row]:
    """Generated-vs-symbolic rows (``quick``: fewer repeats)."""
    problem = load_problem(bundled_problem("uneven_terrain.toml"))
    biped = load_biped(problem.urdf_path())
    sym = pipeline_functions(problem, biped)
    replans = [replan_solver(h, ReplanStrategy.KEYFRAME, problem.planner.gravity,
                             "sqpmethod").solver for h in (1, 3)]
    lib = cached_library([biped.mass_matrix(), biped.nonlinear_effects(),
                          biped.stance_constraint(Stance.LEFT), *sym.qp_data.values(),
                          *sym.algorithm2.values(), *replans], "phasewalk_bench")
    repeats = 15 if quick else 60
    return [*_dynamics_rows(biped, lib, repeats, 20 if quick else 100),
            *_control_rows(problem, biped, lib, repeats),
            *_algorithm2_rows(problem, biped, lib, 2 if quick else 10),
            *_replan_rows(lib, 5 if quick else 30),
            *_sim_rows(problem, biped, lib, 1 if quick else 3)]

