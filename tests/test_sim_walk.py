"""Closed-loop walking on flat terrain (Section 7.1) with the NominalTrajectory of Algorithm 2."""

from __future__ import annotations

import dataclasses
import logging

import casadi as ca
import numpy as np
import pytest

from phasewalk.control import ContactGroup, lyapunov_constants, post_impact_analysis
from phasewalk.model import Biped, load_biped
from phasewalk.planner import plan
from phasewalk.problem import ContactModel, Problem, Push, Simulation
from phasewalk.sim import EventKind, Retarget, SimResult, TickState, apply_push, simulate
from phasewalk.sim.reference import StepReference
from phasewalk.trajectory import NominalTrajectory, generate

_LOG = logging.getLogger(__name__)
HIP_TOLERANCE = 0.02
"""Fig. 3's 'close neighbourhood': hip position error bound after 0.5 s [m]."""


@pytest.fixture(scope="module")
def robot() -> Biped:
    """The bundled biped."""
    return load_biped()


@pytest.fixture(scope="module")
def nominal(flat_problem: Problem, robot: Biped) -> NominalTrajectory:
    """Algorithm 2's nominal outputs for the flat plan."""
    return generate(plan(flat_problem), robot, flat_problem.trajectory)


@pytest.fixture(scope="module")
def assumed_run(flat_problem: Problem, nominal: NominalTrajectory, robot: Biped) -> SimResult:
    """1.0 s of the flat walk under Assumption 2 from Section 7's initial errors."""
    return simulate(flat_problem, nominal, biped=robot, duration=1.0)


def _hip_error(res: SimResult) -> np.ndarray:
    return np.linalg.norm(res.y[:, :3], axis=1)


def test_assumed_hip_error_converges_within_half_a_second(assumed_run: SimResult) -> None:
    """From [−0.2]·3 m and m/s hip errors, |hip error| < 2 cm for t ≥ 0.5 s (Fig. 3)."""
    res = assumed_run
    assert res.outcome.completed, res.outcome
    assert len(res.events_of(EventKind.TOUCHDOWN)) >= 1
    late = res.t >= 0.5
    assert _hip_error(res)[late].max() < HIP_TOLERANCE
    conv = res.convergence_time(HIP_TOLERANCE)
    assert conv is not None and conv < 0.5
    _LOG.info("assumed: converged at %.3f s, final |hip error| %.2e m, RTF %.2f", conv,
              _hip_error(res)[-1], res.real_time_factor)


def test_assumed_reports_contact_violations(assumed_run: SimResult) -> None:
    """Under ``assumed`` limit violations are only events and margins, never a failure."""
    res = assumed_run
    viol = res.events_of(EventKind.CONTACT_VIOLATION)
    assert len(viol) == 0 or all(not e.text.startswith("negative") for e in viol)
    assert (res.margins[:, 0] < 0).any() == any("slips" in e.text for e in viol)
    assert res.margins.shape == (len(res.t), 5) and res.active.shape == (len(res.t), 6)


def test_impacts_feed_post_impact_analysis(assumed_run: SimResult, flat_problem: Problem
                                           ) -> None:
    """Each impact is an ImpactRecord and the run's reset map gives finite L_Δt, L_Δx."""
    res = assumed_run
    assert len(res.impacts) >= 1
    imp = res.impacts[0]
    assert abs(imp.time - imp.nominal_time) < 0.05
    assert res.reset_map is not None
    x_plus = res.reset_map(imp.time, imp.x_minus)
    assert np.abs(x_plus - imp.x_plus).max() < 1e-6
    constants = lyapunov_constants(flat_problem.control.kp, flat_problem.control.kd)
    analysis = post_impact_analysis(constants, res.impacts, res.reset_map)
    assert np.all(np.isfinite(analysis.L_dt)) and np.all(np.isfinite(analysis.L_dx))


def test_enforced_run_reports_binding_constraints(flat_problem: Problem,
                                                  nominal: NominalTrajectory,
                                                  robot: Biped) -> None:
    """Under ``enforced`` the run reports its convergence time, binding rows and outcome."""
    control = dataclasses.replace(flat_problem.control, contact_model=ContactModel.ENFORCED)
    res = simulate(flat_problem.replace(control=control), nominal, biped=robot, duration=1.0)
    assert len(res.t) > 0
    binding = [g.value for g, on in zip(ContactGroup, res.active.any(axis=0), strict=True) if on]
    assert binding, "a contact row should bind from the Section 7 initial errors"
    assert np.all(res.margins[:, :] >= -1e-6)
    if not res.outcome.completed:
        assert res.events_of(EventKind.FAILURE)[-1].text == res.outcome.reason
    conv = res.convergence_time(HIP_TOLERANCE)
    _LOG.info("enforced: outcome %s; binding %s (fractions %s); convergence %s",
              res.outcome, binding, np.round(res.active.mean(axis=0), 3), conv)


def test_push_changes_hip_velocity_only_as_asked(robot: Biped, nominal: NominalTrajectory,
                                                 flat_problem: Problem) -> None:
    """A push jumps the hip velocity by Δ with the stance ankle still (1e-9), and is logged."""
    ref = StepReference(nominal, nominal.plan)
    q, v = robot.solve_inverse_kinematics(nominal.plan.steps[0].stance,
                                          *ref(nominal.plan.steps[0], 0.2)[:2],
                                          np.asarray(nominal.plan.steps[0].foot))
    delta = np.array([0.2, -0.1, 0.0])
    v_plus = apply_push(robot, nominal.plan.steps[0].stance, q, v, delta)
    hip = robot.output_map(nominal.plan.steps[0].stance)(q, v)[1]
    jp = robot.stance_constraint(nominal.plan.steps[0].stance)(q, v)[0]
    assert np.abs(np.asarray(hip)[:3] @ (v_plus - v) - delta).max() < 1e-9
    assert np.abs(np.asarray(jp) @ v_plus).max() < 1e-9

    calls: list[float] = []

    def supervisor(state: TickState) -> Retarget | None:
        calls.append(state.t)
        return Retarget(nominal.plan, nominal, "same plan") if len(calls) == 50 else None

    pushed = flat_problem.replace(push=Push(delta_velocity=(0.2, 0.0, 0.0), at_time=0.1))
    res = simulate(pushed, nominal, biped=robot, duration=0.2, supervisor=supervisor)
    assert len(res.events_of(EventKind.PUSH)) == 1
    assert len(res.events_of(EventKind.REPLAN)) == 1 and len(calls) == len(res.t)


def test_missing_touchdown_is_a_named_failure(robot: Biped, nominal: NominalTrajectory,
                                              flat_problem: Problem) -> None:
    """A step that cannot land ends the run with 'no touchdown' after max_step_overrun."""
    first = nominal.plan.steps[0]
    ref = StepReference(nominal, nominal.plan)
    hold = ref(first, 0.3)[0]
    hold[8] += 0.1  # keep the swing foot 10 cm up for ever

    t = ca.SX.sym("t")
    held = ca.Function("held", [t], [ca.DM(hold), ca.DM.zeros(9), ca.DM.zeros(9)])
    prob = flat_problem.replace(simulation=Simulation(max_step_overrun=0.02))
    res = simulate(prob, held, plan=nominal.plan, biped=robot)
    assert not res.outcome.completed
    assert res.outcome.reason.startswith("no touchdown")
    assert res.outcome.time == pytest.approx(first.t_end + 0.02, abs=2e-3)
