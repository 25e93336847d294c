"""The simulator's RK4 step as one CasADi Function (symbolic and generated) against Pinocchio."""

from __future__ import annotations

import numpy as np
import pytest
from model_fixtures import random_states

from phasewalk.bundled import bundled_problem
from phasewalk.codegen import c_compiler
from phasewalk.model import Biped, load_biped
from phasewalk.planner import plan
from phasewalk.problem import Stance, load_problem
from phasewalk.sim import StanceDynamics, simulate
from phasewalk.sim.dynamics import build_rk4_step
from phasewalk.sim.engine import PinocchioEngine
from phasewalk.trajectory import generate


@pytest.fixture(scope="module")
def robot() -> Biped:
    """The bundled biped."""
    return load_biped()


@pytest.fixture(scope="module")
def steps(robot: Biped) -> dict:
    """The symbolic step Functions per stance."""
    return {s: build_rk4_step(robot, s) for s in Stance}


@pytest.mark.parametrize("stance", list(Stance))
def test_rk4_step_function_equals_pinocchio_rk4(robot: Biped, steps: dict,
                                                stance: Stance) -> None:
    """One RK4 step, the force, the acceleration and the swing ankle equal Pinocchio's (the
    numeric CRBA/RNEA/forwardDynamics path) to 1e-9 on random states and inputs."""
    rng = np.random.default_rng(7)
    pin_dyn, fn_dyn = StanceDynamics(robot), StanceDynamics(robot, steps=steps)
    for q, v in random_states(robot, 8, seed=3):
        tau, tau_ankle = rng.uniform(-60, 60, 6), rng.uniform(-20, 20, 3)
        anchor = rng.uniform(-0.2, 0.2, 3)
        for d in (pin_dyn, fn_dyn):
            d.set_stance(stance, anchor)
        for a, b in zip(pin_dyn.rk4(q, v, tau, tau_ankle, 5e-4),
                        fn_dyn.rk4(q, v, tau, tau_ankle, 5e-4), strict=True):
            np.testing.assert_allclose(b, a, rtol=0, atol=1e-9)
        for a, b in zip(pin_dyn.step_with_guard(q, v, tau, tau_ankle, 5e-4),
                        fn_dyn.step_with_guard(q, v, tau, tau_ankle, 5e-4), strict=True):
            np.testing.assert_allclose(b, a, rtol=0, atol=1e-9)
        for a, b in zip(pin_dyn(q, v, tau, tau_ankle), fn_dyn(q, v, tau, tau_ankle),
                        strict=True):
            np.testing.assert_allclose(b, a, rtol=0, atol=1e-9)


@pytest.mark.skipif(c_compiler() is None, reason="no C compiler (gcc or $CC)")
def test_walk_on_generated_steps_matches_pinocchio_engine(robot: Biped, steps: dict) -> None:
    """The flat walk's first 0.6 s (one touchdown) on the generated steps (with the force
    of the first sub-step reused by advance) matches the Pinocchio engine to 1e-6."""
    from phasewalk.bench.codegen import cached_library

    lib = cached_library(list(steps.values()), "phasewalk_rk4")
    gen = {s: lib.load(f"rk4_{s.value}") for s in Stance}
    problem = load_problem(bundled_problem("flat_terrain.toml"))
    nominal = generate(plan(problem), robot, problem.trajectory)
    sim = problem.simulation
    runs = [simulate(problem, nominal, biped=robot, duration=0.6,
                     engine=PinocchioEngine(robot, sim.sim_step, sim.touchdown_tolerance,
                                            steps=s)) for s in (None, gen)]
    assert runs[0].outcome.completed and runs[1].outcome.completed
    assert sum(e.kind.name == "TOUCHDOWN" for e in runs[0].events) >= 1
    np.testing.assert_allclose(runs[1].t, runs[0].t, atol=1e-9)
    for name in ("q", "v", "tau", "force"):
        np.testing.assert_allclose(getattr(runs[1], name), getattr(runs[0], name), atol=1e-6)


@pytest.mark.skipif(c_compiler() is None, reason="no C compiler (gcc or $CC)")
def test_loop_reproduces_recorded_walk(robot: Biped, steps: dict) -> None:
    """The uneven walk's first 0.9 s (generated tick + generated steps, one touchdown) equals
    the trajectory the loop of main d8ddbac recorded (tests/data/record_sim_loop_reference.py)
    to 1e-9: every per-tick array at every 5th tick, the tick times and the events."""
    from pathlib import Path

    from phasewalk.bench.codegen import cached_library
    from phasewalk.control import Controller
    from phasewalk.tickgen import generated_ticks

    ref = np.load(Path(__file__).parent / "data" / "sim_loop_reference.npz")
    lib = cached_library(list(steps.values()), "phasewalk_rk4")
    gen = {s: lib.load(f"rk4_{s.value}") for s in Stance}
    problem = load_problem(bundled_problem("uneven_terrain.toml"))
    nominal = generate(plan(problem), robot, problem.trajectory)
    sim = problem.simulation
    res = simulate(problem, nominal, biped=robot, duration=0.9,
                   controller=Controller(robot, problem.control,
                                         qp_data=generated_ticks(robot, problem.control)),
                   engine=PinocchioEngine(robot, sim.sim_step, sim.touchdown_tolerance,
                                          steps=gen))
    assert res.outcome.completed == bool(ref["completed"])
    np.testing.assert_allclose(res.t, ref["t"], rtol=0, atol=1e-9)
    for name in ("q", "v", "y", "dy", "p_ref", "tau", "force", "margins", "step", "stance",
                 "bundle", "active", "residual", "command_margins", "ground_moment",
                 "command_force"):
        got = np.asarray(getattr(res, name))[::5]
        assert got.shape == ref[name].shape, name
        np.testing.assert_allclose(got.astype(float), ref[name].astype(float), rtol=0,
                                   atol=1e-9, err_msg=name)
    np.testing.assert_allclose([e.time for e in res.events], ref["event_times"], atol=1e-9)
    assert [e.kind.value for e in res.events] == list(ref["event_kinds"])


def _numpy_margins(limits, tau_ankle: np.ndarray, force: np.ndarray) -> np.ndarray:
    """``control.contact_margins`` as it was written on arrays before it became the float
    evaluator's wrapper (the yaw bounds from ``ContactLimits.yaw_bounds``)."""
    import math

    fx, fy, fz = float(force[0]), float(force[1]), float(force[2])
    friction = limits.friction * fz - math.hypot(fx, fy)
    if fz > 0.0:
        cop_x = limits.half_length - abs(tau_ankle[1]) / fz
        cop_y = limits.half_width - abs(tau_ankle[0]) / fz
    else:
        cop_x, cop_y = -limits.half_length, -limits.half_width
    lo, hi = limits.yaw_bounds(tau_ankle, force)
    tz = float(tau_ankle[2])
    return np.array([friction, fz, cop_x, cop_y, min(tz - lo, hi - tz)])


def test_loop_margins_equal_contact_margins(robot: Biped) -> None:
    """The loop's float margins (``ContactMargins``, the one home; ``contact_margins`` wraps
    it) equal the margins written on arrays with ``ContactLimits.yaw_bounds`` exactly (same
    operations), on random wrenches with positive and non-positive normal force, for the
    true sole and a commanded one with margins and a yaw reserve."""
    from phasewalk.control import ContactLimits, ContactMargins, contact_margins

    rng = np.random.default_rng(11)
    sole = ContactLimits.from_foot(robot.foot, 0.7)
    for limits in (sole, sole.commanded((0.01, 0.005), 0.3)):
        fast = ContactMargins(limits)
        for _ in range(200):
            tau_ankle, force = rng.normal(0, 10, 3), rng.normal(0, 200, 3)
            ref = tuple(_numpy_margins(limits, tau_ankle, force).tolist())
            assert fast(tau_ankle.tolist(), force.tolist()) == ref
            assert tuple(contact_margins(limits, tau_ankle, force).tolist()) == ref


def test_tick_log_grows_and_freezes_by_column() -> None:
    """Rows written past the first capacity survive the growth; each column comes back with
    its width and type."""
    from phasewalk.sim.result import TICK_COLUMNS, TickLog

    log, width = TickLog(capacity=2), sum(w for _, w in TICK_COLUMNS)
    rows = np.arange(5 * width, dtype=float).reshape(5, width) % 2
    for r in rows:
        log.row()[:] = r
    arrays = log.freeze()
    assert len(log) == 5
    start = 0
    for name, w in TICK_COLUMNS:
        expected = rows[:, start:start + w]
        got = arrays[name]
        assert got.shape == ((5,) if w == 1 else (5, w)), name
        np.testing.assert_array_equal(got.reshape(5, w), expected, err_msg=name)
        start += w
    assert arrays["active"].dtype == bool and arrays["step"].dtype.kind == "i"
