"""The condensed torque QP and the one-call C tick against today's 24-variable ProxSuite QP."""

from __future__ import annotations

import dataclasses
import shutil
import subprocess

import numpy as np
import pytest
from model_fixtures import biped, walking_outputs  # noqa: F401 - fixture

from phasewalk.codegen import c_compiler
from phasewalk.control import Controller, TorqueQP
from phasewalk.control.tick import CondensedQP, OneCallTick
from phasewalk.exceptions import ControlError
from phasewalk.model import Biped
from phasewalk.problem import ContactModel, Control, Stance

MODELS = list(ContactModel)
needs_cc = pytest.mark.skipif(c_compiler() is None, reason="no C compiler (gcc or $CC)")
TOL = 1e-8


def _cases(biped: Biped, stance: Stance, n: int, seed: int) -> list[tuple[np.ndarray, ...]]:
    """(q, v, p, ṗ, p̈, support): IK states, references off by up to 5 cm / 0.5 m/s and
    accelerations up to 8 m/s², so torque rows (and under ``enforced`` contact rows) bind."""
    rng = np.random.default_rng(seed)
    side = 0.1 if stance is Stance.LEFT else -0.1
    out = []
    for p, dp, ankle in walking_outputs(n, seed=seed, stance_y=side):
        q, v = biped.solve_inverse_kinematics(stance, p, dp, ankle)
        out.append((q, v, p + rng.uniform(-0.05, 0.05, 9), dp + rng.uniform(-0.5, 0.5, 9),
                    rng.uniform(-8.0, 8.0, 9), float(rng.choice([1.0, rng.uniform(0.25, 1)]))))
    return out


def _reference(biped: Biped, control: Control, stance: Stance) -> TorqueQP:
    return TorqueQP(biped, control, stance, eps=1e-12)


def _compare(solver: object, ref: TorqueQP, cases: list[tuple[np.ndarray, ...]]
             ) -> tuple[int, int]:
    """Assert equal solutions and active groups; returns (#torque-active, #contact-active)."""
    torque = contact = 0
    for q, v, p, dp, ddp, support in cases:
        solver.set_support(support)  # type: ignore[attr-defined]
        ref.set_support(support)
        got = solver.solve(q, v, p, dp, ddp)  # type: ignore[attr-defined]
        try:
            want = ref.solve(q, v, p, dp, ddp)
        except ControlError:  # ProxSuite's warm start from a far-off case can report the
            want = ref.solve(q, v, p, dp, ddp)  # wrench-cone QP infeasible; cold retry
        assert np.abs(got.x - want.x).max() < TOL
        np.testing.assert_allclose(got.y, want.y, atol=1e-12)
        np.testing.assert_allclose(got.dy, want.dy, atol=1e-12)
        assert abs(got.residual - want.residual) < TOL
        # Active groups are named by their multipliers, which are not unique where dependent
        # rows bind together (corners of the wrench cone): a group either solver calls active
        # must have a row at its bound, and both see a binding row or neither does.
        rows = ref._c_mat @ want.x  # noqa: SLF001
        lo, up = ref._out["l"], ref._out["u"]  # noqa: SLF001
        binding = np.zeros_like(want.active)
        binding[ref._group_of_row[(rows - lo < 1e-7) | (up - rows < 1e-7)]] = True  # noqa: SLF001
        assert (got.active <= binding).all() and (want.active <= binding).all()
        assert got.active.any() == want.active.any()
        assert got.active[0] == want.active[0]  # torque rows are independent
        torque += bool(want.active[0])
        contact += bool(want.active[1:].any())
    return torque, contact


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("stance", [Stance.LEFT, Stance.RIGHT])
def test_condensed_qp_equals_full_qp(biped: Biped, model: ContactModel, stance: Stance) -> None:
    """The 9-variable condensed QP (ProxSuite) has the 24-variable QP's solution (1e-8, same
    active groups), also where torque rows and (``enforced``) contact rows bind."""
    control = Control(contact_model=model)
    cases = _cases(biped, stance, 12, seed=5)
    torque, contact = _compare(CondensedQP(biped, control, stance, eps=1e-12),
                               _reference(biped, control, stance), cases)
    assert torque > 0
    assert contact > 0 if model is ContactModel.ENFORCED else contact == 0


def test_controller_uses_the_condensed_qp(biped: Biped) -> None:
    """The default Controller solves the condensed QP."""
    assert isinstance(Controller(biped, Control()).qp(Stance.LEFT), CondensedQP)


@pytest.fixture(scope="module")
def ticks(biped: Biped) -> dict[ContactModel, dict]:
    from phasewalk.tickgen import generated_ticks

    if c_compiler() is None:
        pytest.skip("no C compiler (gcc or $CC)")
    return {m: generated_ticks(biped, Control(contact_model=m)) for m in MODELS}


@needs_cc
@pytest.mark.parametrize("model", MODELS)
def test_one_call_tick_equals_full_qp(biped: Biped, ticks: dict, model: ContactModel) -> None:
    """The generated C tick (data + Goldfarb–Idnani) has the full QP's solution (1e-8)."""
    control = Control(contact_model=model)
    contact = 0
    for stance in Stance:
        tick = Controller(biped, control, qp_data=ticks[model]).qp(stance)
        assert isinstance(tick, OneCallTick)
        contact += _compare(tick, _reference(biped, control, stance),
                            _cases(biped, stance, 12, seed=9))[1]
    assert contact > 0 if model is ContactModel.ENFORCED else contact == 0


@needs_cc
def test_one_call_tick_reports_failures(biped: Biped, ticks: dict) -> None:
    """NaN inputs and an infeasible QP raise ControlError with the C status."""
    from phasewalk.tickgen import generated_ticks

    q, v, p, dp, ddp, _ = _cases(biped, Stance.LEFT, 1, seed=2)[0]
    tick = OneCallTick(biped, Control(), Stance.LEFT, ticks[ContactModel.ASSUMED][Stance.LEFT])
    with pytest.raises(ControlError, match="PW_TICK_BAD_INPUT"):
        tick.solve(q, v * np.nan, p, dp, ddp)
    with pytest.raises(ControlError, match="PW_QP_INFEASIBLE"):  # l > u on the torque rows
        crossed = generated_ticks(biped, Control(), torque_limit=np.full(6, -1.0))
        OneCallTick(biped, Control(), Stance.LEFT, crossed[Stance.LEFT]).solve(q, v, p, dp, ddp)
    with pytest.raises(ControlError, match="MISMATCH"):
        OneCallTick(biped, Control(contact_model=ContactModel.ENFORCED), Stance.LEFT,
                    ticks[ContactModel.ASSUMED][Stance.LEFT])


@needs_cc
@pytest.mark.skipif(shutil.which("make") is None, reason="no make")
def test_c_program_prints_the_python_ticks_torques(biped: Biped, ticks: dict, tmp_path) -> None:
    """``make`` builds the standalone program from the generated files with gcc alone, and
    its torques on recorded states match the Python tick to 1e-9."""
    from phasewalk.tickgen import RecordedStates, write_states, write_tick

    control = Control(contact_model=ContactModel.ENFORCED)
    rows = [(s, *c) for s in Stance for c in _cases(biped, s, 6, seed=4)]
    states = RecordedStates(np.array([0 if r[0] is Stance.LEFT else 1 for r in rows]),
                            *(np.array([r[i] for r in rows]) for i in range(1, 6)),
                            np.array([r[6] for r in rows]), np.full(9, control.kp),
                            np.full(9, control.kd), control.regularization)
    folder = write_tick(biped, control, tmp_path / "c_tick")
    write_states(states, folder / "states.txt")
    subprocess.run(["make", "-s", "-C", str(folder)], check=True, capture_output=True)
    proc = subprocess.run([str(folder / "pw_tick_demo"), "states.txt", "2"], cwd=folder,
                          capture_output=True, text=True, check=True)
    lines = [ln.split() for ln in proc.stdout.splitlines() if ln.startswith("tick ")]
    assert len(lines) == len(rows)
    assert proc.stdout.splitlines()[-1].startswith("timing ticks")
    controller = Controller(biped, control, qp_data=ticks[ContactModel.ENFORCED])
    for (stance, q, v, p, dp, ddp, support), ln in zip(rows, lines, strict=True):
        assert ln[4:6] == ["status", "0"] and ln[6] == "tau" and ln[13] == "tau_ankle"
        controller.qp(stance).set_support(support)
        sol = controller(stance, q, v, p, dp, ddp)
        printed = np.array([float(x) for x in ln[7:13] + ln[14:17] + ln[18:21]])
        want = np.concatenate([sol.tau, sol.tau_ankle, sol.force])
        assert np.abs(printed - want).max() < 1e-9


def test_condensed_qp_uses_the_commanded_sole(biped: Biped) -> None:
    """Margins shrink the enforced rows: a CoP margin makes the CoP rows bind earlier."""
    base = Control(contact_model=ContactModel.ENFORCED)
    narrow = dataclasses.replace(base, cop_margin=(0.05, 0.03))
    case = _cases(biped, Stance.LEFT, 6, seed=5)
    _compare(CondensedQP(biped, narrow, Stance.LEFT, eps=1e-12),
             _reference(biped, narrow, Stance.LEFT), case)


@needs_cc
def test_tick_with_references_equals_step_reference(biped: Biped, ticks: dict) -> None:
    """The one-call tick's own references (step θ at t, extended linearly outside the step's
    window) equal StepReference's to 1e-12, and its solution the tick on those references."""
    from phasewalk.bundled import bundled_problem
    from phasewalk.planner import plan
    from phasewalk.problem import load_problem
    from phasewalk.sim.reference import StepReference
    from phasewalk.trajectory import generate

    problem = load_problem(bundled_problem("flat_terrain.toml"))
    nominal = generate(plan(problem), biped, problem.trajectory)
    reference = StepReference(nominal, nominal.plan)
    controller = Controller(biped, problem.control, qp_data=ticks[ContactModel.ASSUMED])
    for step in nominal.plan.steps[:3]:
        rec = next(r for r in nominal.steps if r.index == step.index)
        tick = controller.qp(step.stance)
        for t in (step.t_start - 0.02, step.t_start, 0.5 * (step.t_start + step.t_end),
                  step.t_end - 1e-12, step.t_end + 0.03):
            want = reference(step, t)
            sol, *got = tick.solve_at(rec.q, rec.v_minus, t, reference.parameters(step.index),
                                      step.t_start, step.t_end)
            for a, b in zip(got, want, strict=True):
                np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
            np.testing.assert_array_equal(sol.x, tick.solve(rec.q, rec.v_minus, *want).x)


@needs_cc
def test_walk_on_the_one_call_tick_matches_the_condensed_qp(biped: Biped, ticks: dict) -> None:
    """The flat walk's first 0.6 s with the one-call tick (references in the call) matches
    the default controller (symbolic condensed data + ProxSuite) to 1e-6."""
    from phasewalk.bundled import bundled_problem
    from phasewalk.planner import plan
    from phasewalk.problem import load_problem
    from phasewalk.sim import simulate
    from phasewalk.trajectory import generate

    problem = load_problem(bundled_problem("flat_terrain.toml"))
    nominal = generate(plan(problem), biped, problem.trajectory)
    gen = Controller(biped, problem.control, qp_data=ticks[problem.control.contact_model])
    runs = [simulate(problem, nominal, biped=biped, duration=0.6, controller=c)
            for c in (Controller(biped, problem.control), gen)]
    assert all(r.outcome.completed for r in runs)
    np.testing.assert_allclose(runs[1].t, runs[0].t, atol=1e-9)
    for name in ("q", "v", "tau", "p_ref"):
        np.testing.assert_allclose(getattr(runs[1], name), getattr(runs[0], name), atol=1e-6)
