"""``run_walk``'s defaults where a C compiler exists: the one-call generated tick (else the
symbolic condensed QP + ProxSuite) and the Pinocchio engine's generated RK4 sub-steps (else
Pinocchio's RK4 from Python); each walks the same as the path it replaces."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from phasewalk.bundled import bundled_problem
from phasewalk.codegen import c_compiler
from phasewalk.control.tick import CondensedQP, OneCallTick
from phasewalk.model import load_biped
from phasewalk.problem import ContactModel, InitialError, Stance, load_problem
from phasewalk.sim.walk import prepared_controller, run_walk
from phasewalk.trajectory import generate

needs_cc = pytest.mark.skipif(c_compiler() is None, reason="no C compiler (gcc or $CC)")


@needs_cc
def test_default_controller_is_the_generated_tick() -> None:
    """Default: OneCallTick on both stances; generated_tick=False: CondensedQP."""
    from phasewalk.planner import plan

    problem = load_problem(bundled_problem("flat_terrain.toml"))
    biped = load_biped(problem.urdf_path())
    nominal = generate(plan(problem), biped, problem.trajectory)
    default = prepared_controller(biped, problem, nominal)
    symbolic = prepared_controller(biped, problem, nominal, generated_tick=False)
    for s in Stance:
        assert isinstance(default.qp(s), OneCallTick)
        assert isinstance(symbolic.qp(s), CondensedQP)


def test_without_a_compiler_the_symbolic_tick_runs(monkeypatch) -> None:
    """No C compiler: the default falls back to the symbolic condensed QP."""
    import phasewalk.codegen as codegen
    from phasewalk.planner import plan

    monkeypatch.setattr(codegen, "c_compiler", lambda: None)
    problem = load_problem(bundled_problem("flat_terrain.toml"))
    biped = load_biped(problem.urdf_path())
    nominal = generate(plan(problem), biped, problem.trajectory)
    controller = prepared_controller(biped, problem, nominal)
    assert all(isinstance(controller.qp(s), CondensedQP) for s in Stance)


@needs_cc
@pytest.mark.parametrize("model", list(ContactModel))
def test_generated_and_symbolic_ticks_walk_the_same(model: ContactModel) -> None:
    """The flat walk's first 0.8 s (one touchdown) under both ticks (``assumed`` from
    Section 7's initial errors; ``enforced`` from 2 cm / 0.05 m/s, as Section 7's fail at
    0.16 s under it): the same ticks and events, configurations equal to 1e-11 on every tick
    and torques to 1e-7 (measured: 2.3e-13 / 1.3e-8 assumed, 1.5e-12 / 2.1e-8 enforced; the
    two QP solvers' tolerances, ProxSuite's eps_abs 1e-10 against an exact active set; over
    the whole default walks q differs by 2.3e-13 flat, 8.4e-12 uneven, 2.8e-11
    push_recovery)."""
    problem = load_problem(bundled_problem("flat_terrain.toml"))
    problem = problem.replace(control=dataclasses.replace(problem.control, contact_model=model))
    if model is ContactModel.ENFORCED:
        problem = problem.replace(initial_error=InitialError((-0.02, -0.02, -0.02),
                                                             (-0.05, -0.05, -0.05)))
    biped = load_biped(problem.urdf_path())
    gen = run_walk(problem, biped=biped, duration=0.8, generated_tick=True).result
    sym = run_walk(problem, biped=biped, duration=0.8, generated_tick=False).result
    assert gen.outcome.completed and sym.outcome.completed
    assert gen.t.shape == sym.t.shape
    np.testing.assert_allclose(gen.t, sym.t, rtol=0, atol=1e-11)
    np.testing.assert_allclose(gen.q, sym.q, rtol=0, atol=1e-11)
    np.testing.assert_allclose(gen.tau, sym.tau, rtol=0, atol=1e-7)
    assert [e.kind for e in gen.events] == [e.kind for e in sym.events]


@needs_cc
def test_walk_engine_defaults_to_the_generated_steps() -> None:
    """run_walk's Pinocchio engine: the generated RK4 sub-steps by default, and the walk equal
    to the one on Pinocchio's RK4 from Python: the flat walk's first 0.8 s, the same ticks, q
    to 1e-13 and the ground force to 1e-10 (measured 4.4e-16 / 2.7e-12; over whole default
    walks q differs by 2e-12 on push_recovery, 2e-15 on the flat and uneven walks)."""
    from phasewalk.planner import plan
    from phasewalk.sim.simulator import make_engine

    problem = load_problem(bundled_problem("flat_terrain.toml"))
    biped = load_biped(problem.urdf_path())
    p = plan(problem)
    assert make_engine(problem, biped, p, None).dyn.steps is not None
    assert make_engine(problem, biped, p).dyn.steps is None  # simulate()'s default
    gen = run_walk(problem, biped=biped, duration=0.8).result
    py = run_walk(problem, biped=biped, duration=0.8, generated_steps=False).result
    assert gen.outcome.completed and py.outcome.completed and gen.t.shape == py.t.shape
    np.testing.assert_allclose(gen.t, py.t, rtol=0, atol=1e-13)
    np.testing.assert_allclose(gen.q, py.q, rtol=0, atol=1e-13)
    np.testing.assert_allclose(gen.force, py.force, rtol=0, atol=1e-10)
