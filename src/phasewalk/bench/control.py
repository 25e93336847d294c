"""``phasewalk bench`` suite for the controller and the simulator.

Rows: the median control tick (QP data from the CasADi Function + warm-started ProxSuite
solve) beside the closed-form law in numpy (Pinocchio terms + a 24×24 solve), under both
contact models; the simulator's wall time per simulated second of the flat walk (target
0.5 s, i.e. a real-time factor of 2); and the whole loop on the MuJoCo engine beside the
Pinocchio engine (wall and CPU per simulated second, target 0.2 s; the build of each run's
controller and engine timed on its own, outside the loop's timer).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from phasewalk.bench.core import Row, Timing, time_call
from phasewalk.bundled import bundled_problem
from phasewalk.control import Controller, PinocchioTerms, closed_form_law
from phasewalk.model import Biped, load_biped
from phasewalk.planner import plan
from phasewalk.problem import ContactModel, Problem, load_problem
from phasewalk.sim import simulate
from phasewalk.sim.reference import StepReference
from phasewalk.trajectory import NominalTrajectory, generate

__all__ = ["suite"]

_FLAT = "flat_terrain.toml"


def suite(quick: bool) -> list[Row]:
    """Control-tick and real-time-factor rows (``quick``: fewer repeats, 0.5 s simulated)."""
    problem = load_problem(bundled_problem(_FLAT))
    biped = load_biped(problem.urdf_path())
    nominal = generate(plan(problem), biped, problem.trajectory)
    first = nominal.plan.steps[0]
    reference = StepReference(nominal, nominal.plan)
    p, dp, ddp = reference(first, 0.3)
    q, v = biped.solve_inverse_kinematics(first.stance, p, dp, np.asarray(first.foot))
    p_off = p + 0.01
    repeats = 30 if quick else 200
    terms = PinocchioTerms(biped)
    closed = time_call(lambda: closed_form_law(terms(first.stance, q, v), v, p_off, dp, ddp,
                                               problem.control.kp, problem.control.kd),
                       repeats=repeats, number=20)
    rows = []
    for model in ContactModel:
        control = dataclasses.replace(problem.control, contact_model=model)
        controller = Controller(biped, control)
        tick = time_call(lambda c=controller: c(first.stance, q, v, p_off, dp, ddp),
                         repeats=repeats, number=20)
        rows.append(Row(f"control tick (QP data + warm ProxSuite), {model.value}", tick,
                        "closed-form law, numpy", closed, "< 200 µs", 200e-6))
    horizon = 0.5 if quick else 1.5
    samples = []
    for _ in range(1 if quick else 3):
        t0 = time.perf_counter()
        res = simulate(problem, nominal, biped=biped, duration=horizon)
        samples.append((time.perf_counter() - t0) / max(res.t[-1] - res.t[0], 1e-9))
    med = float(np.median(samples))
    rows.append(Row(f"simulator wall time per simulated second (flat walk, {horizon:g} s)",
                    Timing(med, min(samples), max(samples), len(samples)),
                    target="< 0.5 s (2x faster than real time)", target_s=0.5))
    rows += _engine_rows(problem, biped, nominal, horizon, 1 if quick else 3)
    rows.append(_supervisor_row(problem, biped, nominal, repeats))
    return rows


def _supervisor_row(problem: Problem, biped: Biped, nominal: NominalTrajectory,
                    repeats: int) -> Row:
    """The supervisor's per-tick work in isolation (a mid-step state of the nominal, no
    disturbance): the whole ``Replanner`` call (classification and detection in one native
    call, ``sim.monitor``, and the hand-over checks) beside the classification alone on the
    path before it (``Automaton.classify`` of ``NominalTrajectory.com_state``, whose detector
    ran in numpy after it)."""
    from phasewalk.sim.reference import TickState
    from phasewalk.sim.supervisor import Replanner

    sup = Replanner(problem, biped, nominal.plan, nominal, enabled=False)
    rec = nominal.steps[min(1, len(nominal.steps) - 1)]
    t = 0.5 * (rec.t_start + rec.t_end)
    p, dp, _ = nominal.step_reference(rec.index, t)
    q, v = biped.solve_inverse_kinematics(rec.stance, p, dp, np.asarray(rec.stance_ankle))
    state = TickState(t, q, v, rec.index, rec.stance)
    whole = time_call(lambda: sup(state), repeats=repeats, number=50)
    auto = sup.automaton
    before = time_call(lambda: auto.classify(t, nominal.com_state(q, v)), repeats=repeats,
                       number=50)
    return Row("supervisor per tick, isolated: Replanner call (classification + detection in "
               "one native call, hand-over checks)", whole,
               "before: the classification alone (Automaton.classify of com_state; the "
               "detector's numpy came on top)", before)


def _engine_rows(problem: Problem, biped: Biped, nominal: NominalTrajectory, horizon: float,
                 repeats: int) -> list[Row]:
    """The whole loop's wall and CPU time per simulated second on MuJoCo beside the Pinocchio
    engine (flat walk, enforced sole, small initial errors), each run's controller and engine
    built before its timer starts (the build is its own row).

    Controllers: the default of ``run_walk`` (``sim.walk.prepared_controller``: the one-call
    generated tick where a C compiler exists, else the symbolic condensed QP + ProxSuite),
    and on MuJoCo also the symbolic condensed QP + ProxSuite, the loop before. Engines:
    MuJoCo; Pinocchio as ``make_engine`` builds it (Pinocchio's RK4 from Python) and with the
    generated RK4 sub-steps (where a C compiler exists)."""
    from phasewalk.codegen import CodegenError, c_compiler
    from phasewalk.problem import EngineKind, InitialError, Stance
    from phasewalk.sim.dynamics import generated_rk4_steps
    from phasewalk.sim.engine import PinocchioEngine
    from phasewalk.sim.simulator import make_engine
    from phasewalk.sim.walk import prepared_controller

    small = problem.replace(
        control=dataclasses.replace(problem.control, contact_model=ContactModel.ENFORCED),
        initial_error=InitialError((-0.02, -0.02, -0.02), (-0.05, -0.05, -0.05)))
    on = {e: small.replace(physics=dataclasses.replace(small.physics, engine=e))
          for e in EngineKind}
    steps = None
    if c_compiler() is not None:
        try:
            steps = generated_rk4_steps(biped)
        except CodegenError:
            steps = None
    sim = problem.simulation

    def engine_of(key: str, pr: Problem) -> object:
        if key == "pinocchio, generated RK4":
            return PinocchioEngine(biped, sim.sim_step, sim.touchdown_tolerance, steps=steps)
        return make_engine(pr, biped, nominal.plan)

    variants = [("mujoco", EngineKind.MUJOCO, None), ("mujoco", EngineKind.MUJOCO, False),
                ("pinocchio", EngineKind.PINOCCHIO, None)]
    if steps is not None:
        variants.append(("pinocchio, generated RK4", EngineKind.PINOCCHIO, None))
    wall: dict[tuple, list[float]] = {}
    cpu: dict[tuple, list[float]] = {}
    build: dict[tuple, list[float]] = {}
    kinds: dict[tuple, str] = {}
    for _ in range(repeats):  # interleaved: a load change hits every variant alike
        for key, kind, generated in variants:
            pr = on[kind]
            b0 = time.perf_counter()
            controller = prepared_controller(biped, pr, nominal, generated_tick=generated)
            engine = engine_of(key, pr)
            built = time.perf_counter() - b0
            w0, c0 = time.perf_counter(), time.process_time()
            res = simulate(pr, nominal, biped=biped, duration=horizon, controller=controller,
                           engine=engine)  # type: ignore[arg-type]
            w1, c1 = time.perf_counter() - w0, time.process_time() - c0
            span = max(res.t[-1] - res.t[0], 1e-9)
            v = (key, generated)
            wall.setdefault(v, []).append(w1 / span)
            cpu.setdefault(v, []).append(c1 / span)
            build.setdefault(v, []).append(built)
            kinds[v] = ("one-call generated tick"
                        if hasattr(controller.qp(Stance.LEFT), "solve_at")
                        else "symbolic condensed QP + ProxSuite")
    t = {v: Timing.of(x) for v, x in wall.items()}
    c = {v: Timing.of(x) for v, x in cpu.items()}
    b = {v: Timing.of(x) for v, x in build.items()}
    mj, mj_old, pin = ("mujoco", None), ("mujoco", False), ("pinocchio", None)
    pin_gen = ("pinocchio, generated RK4", None)
    figure = (f"MuJoCo engine: loop wall time per simulated second (flat walk, enforced, "
              f"{horizon:g} s; {kinds[mj]}; controller and engine built before the timer)")
    target = dict(target="< 0.2 s (5x faster than real time)", target_s=0.2)
    rows = [Row(figure, t[mj], f"Pinocchio engine (Pinocchio RK4 from Python), same walk, "
                f"{kinds[pin]}", t[pin], **target)]
    if pin_gen in t:
        rows.append(Row(figure, t[mj], f"Pinocchio engine with generated RK4 steps, same walk, "
                        f"{kinds[pin_gen]}", t[pin_gen]))
    rows += [Row(figure, t[mj], f"before: MuJoCo with the {kinds[mj_old]}, same walk",
                 t[mj_old]),
             Row("MuJoCo engine: the same loop's process CPU time per simulated second",
                 c[mj], "Pinocchio engine, same, CPU", c[pin], **target),
             Row("MuJoCo engine: build per run, outside the loop's timer (MJCF from the URDF, "
                 f"MjModel compile, {kinds[mj]} loaded and run once per stance)", b[mj],
                 "Pinocchio engine, same controller build", b[pin])]
    return rows
