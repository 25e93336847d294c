"""``phasewalk bench`` suite for the controller and the simulator.

Rows: the median control tick (QP data from the CasADi Function + warm-started ProxSuite
solve) beside the closed-form law in numpy (Pinocchio terms + a 24×24 solve), under both
contact models; and the simulator's wall time per simulated second of the flat walk (target
0.5 s, i.e. a real-time factor of 2).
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
    rows.append(_engine_row(problem, biped, nominal, horizon, 1 if quick else 3))
    return rows


def _engine_row(problem: Problem, biped: Biped, nominal: NominalTrajectory, horizon: float,
                repeats: int) -> Row:
    """The whole loop's wall time per simulated second on MuJoCo beside the Pinocchio engine
    (flat walk, enforced sole, small initial errors; engine built once per run, inside)."""
    from phasewalk.problem import EngineKind, InitialError

    small = problem.replace(
        control=dataclasses.replace(problem.control, contact_model=ContactModel.ENFORCED),
        initial_error=InitialError((-0.02, -0.02, -0.02), (-0.05, -0.05, -0.05)))
    timing = {}
    for engine in EngineKind:
        pr = small.replace(physics=dataclasses.replace(small.physics, engine=engine))
        samples = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            res = simulate(pr, nominal, biped=biped, duration=horizon)
            samples.append((time.perf_counter() - t0) / max(res.t[-1] - res.t[0], 1e-9))
        timing[engine] = Timing(float(np.median(samples)), min(samples), max(samples),
                                len(samples))
    return Row(f"MuJoCo engine: loop wall time per simulated second (flat, enforced, "
               f"{horizon:g} s)", timing[EngineKind.MUJOCO], "Pinocchio engine, same walk",
               timing[EngineKind.PINOCCHIO], "< 0.2 s (5x faster than real time)", 0.2)
