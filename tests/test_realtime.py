"""The real-time re-planning path: one prebuilt reference Function, the vectorized reach check,
partial regeneration and its completion (trajectory/nominal.py, sim/reference.py)."""

from __future__ import annotations

import numpy as np
import pytest

from phasewalk.exceptions import UnreachableError
from phasewalk.model import load_biped
from phasewalk.planner import plan, pushed_state, solve_replan
from phasewalk.problem import Problem, load_problem
from phasewalk.sim.reference import StepReference
from phasewalk.trajectory import complete, generate, regenerate
from phasewalk.trajectory.output_functions import unreachable_samples as _unreachable


@pytest.fixture(scope="module")
def case(problems_dir):
    """The push problem, its robot, plan and nominal trajectory."""
    problem: Problem = load_problem(problems_dir / "push_recovery.toml")
    biped = load_biped(problem.urdf_path())
    p = plan(problem)
    return problem, biped, p, generate(p, biped, problem.trajectory)


def test_vectorized_reach_check_agrees_with_the_checked_ik(case) -> None:
    """On 60 perturbed output samples (about half of them out of reach or out of the joint
    limits) the one-call check fails exactly the samples that Biped.solve_inverse_kinematics
    rejects."""
    _, biped, _, nom = case
    rec = nom.steps[2]
    rng = np.random.default_rng(3)
    t = np.linspace(rec.t_start, rec.t_end, 60)
    base = np.array([nom.step_reference(rec.index, float(ti)) for ti in t])  # (60, 3, 9)
    p = base[:, 0, :].T + rng.normal(0.0, 0.08, (9, 60)) * np.r_[1, 1, 1, 2, 2, 2, 1, 1, 1][:, None]
    dp = base[:, 1, :].T
    fails = set(_unreachable(biped, rec.stance, p, dp, rec.stance_ankle))
    expected = set()
    for i in range(60):
        try:
            biped.solve_inverse_kinematics(rec.stance, p[:, i], dp[:, i], rec.stance_ankle)
        except UnreachableError:
            expected.add(i)
    assert 10 < len(expected) < 50
    assert fails == expected


def test_step_reference_matches_the_outputs_function(case) -> None:
    """The per-step evaluation through the one step_outputs Function equals the trajectory's
    own outputs Function inside each window (1e-12), and extends linearly outside it."""
    _, _, p, nom = case
    ref = StepReference(nom, p)
    for s in p.steps:
        for t in np.linspace(s.t_start, s.t_end - 1e-6, 7):
            got = ref(s, float(t))
            want = [np.asarray(o).ravel() for o in nom.outputs(float(t))]
            for a, b in zip(got, want, strict=True):
                np.testing.assert_allclose(a, b, atol=1e-12)
    s = p.steps[3]
    late = s.t_end + 0.02
    p_late, dp_late, ddp_late = ref(s, late)
    p_edge, dp_edge, _ = ref(s, s.t_end - 1e-9)
    np.testing.assert_allclose(p_late, p_edge + dp_edge * (late - s.t_end + 1e-9), atol=1e-12)
    assert not ddp_late.any()


def test_partial_regeneration_completes_to_the_full_one(case) -> None:
    """Regenerating the first two steps and completing the rest gives the records of a full
    regeneration (touchdown velocities 1e-7 m/s, curves 1e-7 m); the partial trajectory has
    references for steps 3 and 4 only."""
    problem, biped, p, nom = case
    t, state = pushed_state(p, problem.push)
    res = solve_replan(p, problem.planner, problem.replanning, t, state, step=3,
                       swing_foot=nom.at(t)[0][6:9])
    full = regenerate(nom, res.plan, biped, from_step=3)
    part = regenerate(nom, res.plan, biped, from_step=3, steps=2)
    assert not part.complete and [r.index for r in part.steps][-3:] == [2, 3, 4]
    ref = StepReference(part, res.plan)
    assert ref.has_step(4) and not ref.has_step(5)
    done = complete(part, biped, previous=nom)
    assert done.complete and len(done.steps) == len(full.steps)
    for a, b in zip(done.steps, full.steps, strict=True):
        assert a.index == b.index
        np.testing.assert_allclose(a.touchdown_velocity, b.touchdown_velocity, atol=1e-7)
        np.testing.assert_allclose(a.swing_control, b.swing_control, atol=1e-7)


def test_measured_latency_is_the_wall_time_and_the_keys_parse(case, tmp_path) -> None:
    """``latency_model = "measured"`` (from TOML) applies the re-plan after the wall time the
    first references took; ``latency`` outside [0, 1] s is refused naming the field."""
    import dataclasses

    from phasewalk.exceptions import ProblemError
    from phasewalk.problem import LatencyModel, Replanning
    from phasewalk.sim.result import EventKind
    from phasewalk.sim.walk import run_walk

    problem, biped, _, _ = case
    from pathlib import Path

    text = (Path(problem.base_dir) / "push_recovery.toml").read_text(encoding="utf-8")
    path = tmp_path / "measured.toml"
    path.write_text(text.replace("[replanning]\n", "[replanning]\nlatency_model = \"measured\"\n"
                                 "adoption = \"always\"\n"), encoding="utf-8")
    measured = load_problem(path)
    assert measured.replanning.latency_model is LatencyModel.MEASURED
    with pytest.raises(ProblemError, match="latency"):
        Replanning(latency=1.5)
    walk = run_walk(measured, biped=biped, duration=1.8)
    (rec,) = walk.replans
    assert rec.latency == rec.wall_first > 0.0
    ready = rec.time + rec.wall_first
    if rec.applied:  # took effect once this machine's wall time had passed
        (event,) = walk.result.events_of(EventKind.REPLAN)
        assert ready - 1e-12 <= event.time <= ready + measured.simulation.control_period
    else:  # the foot landed before the first tick at or after ``ready`` (a loaded
        # machine; references change only at ticks): dropped at the landing
        (event,) = walk.result.events_of(EventKind.REPLAN_FAILED)
        assert "dropped" in event.text
        assert event.time < ready + measured.simulation.control_period
    assert dataclasses.replace(measured.replanning, latency=0.0).latency == 0.0


def test_prospects_inverse_dynamics_match_the_torque_qp(case) -> None:
    """On the references (zero tracking error) the prediction's hip/knee torques, ankle torque
    and ground force equal the torque QP's (assumed contact: no contact rows; λ = 1e-8) to
    1e-4 N·m / N."""
    import dataclasses

    from phasewalk.control import Controller
    from phasewalk.problem import ContactModel
    from phasewalk.sim.prediction_functions import wrench_function

    problem, biped, _, nom = case
    control = dataclasses.replace(problem.control, contact_model=ContactModel.ASSUMED)
    qp = Controller(biped, control)
    for rec in nom.steps[1:4]:
        t = rec.t_start + 0.4 * (rec.t_end - rec.t_start)
        p, dp, ddp = nom.step_reference(rec.index, t)
        q, v = biped.solve_inverse_kinematics(rec.stance, p, dp, rec.stance_ankle)
        sol = qp(rec.stance, q, v, p, dp, ddp)
        out = np.asarray(wrench_function(biped, rec.stance, 1)(p, dp, ddp, rec.stance_ankle))
        np.testing.assert_allclose(out[0:12, 0], q, atol=1e-9)
        np.testing.assert_allclose(out[24:30, 0], sol.tau, atol=1e-4)
        np.testing.assert_allclose(out[30:33, 0], sol.tau_ankle, atol=1e-4)
        np.testing.assert_allclose(out[33:36, 0], sol.force, atol=1e-4)


def _push_ticks(problem, biped, strategy, adoption):
    """A supervisor fed Pinocchio-IK states of step 3's reference, +0.2 m/s at x ≈ 0.7 m."""
    import dataclasses

    from phasewalk.sim.reference import TickState
    from phasewalk.sim.walk import Replanner

    r = dataclasses.replace(problem.replanning, strategy=strategy, adoption=adoption,
                            latency=0.0)
    pr = problem.replace(replanning=r)
    p = plan(pr)
    sup = Replanner(pr, biped, p, generate(p, biped, pr.trajectory))
    t_push, _ = pushed_state(p, problem.push)
    s3 = p.steps[2]
    reply = None
    for i in range(4):
        t = t_push + (i - 3) * pr.simulation.control_period
        rp, rdp, _ = sup.nominal.step_reference(3, t)
        q, v = biped.solve_inverse_kinematics(s3.stance, rp, rdp, np.asarray(s3.foot))
        v = v.copy()
        v[0] += 0.2 if i == 3 else 0.0
        reply = sup(TickState(t, q, v, 3, s3.stance))
    return sup, reply


def test_a_sagittal_sole_candidate_is_adopted_from_the_ik_state(case) -> None:
    """From the same Pinocchio-IK state (+0.2 m/s forward at x ≈ 0.7 m) the CoM-surface
    re-plan's candidates include step 3 on the toe (``SAGITTAL_COP_FRACTION``): predicted
    within reach over the window where the plan in effect is not, it is adopted."""
    from phasewalk.problem import Adoption, ReplanStrategy

    problem, biped, _, _ = case
    sup, reply = _push_ticks(problem, biped, ReplanStrategy.COM_SURFACE, Adoption.PREDICTED)
    assert reply is not None and len(sup.replans) == 1
    (first, *_) = sup.replans[0].plan.steps
    assert first.index == 3 and first.cop[0] > 0.0  # toward the toe: brakes the forward push


def test_a_declined_replan_is_an_event_and_hands_nothing_over(case, monkeypatch) -> None:
    """The Section 7.3 CoM-surface re-plan (H = 1) from the Pinocchio-IK state, without the
    sagittal sole candidates (session 7: with them the toe candidate is adopted, the test
    above), brings a joint within 0.1 rad of its limit (predicted 0.08 rad; the walk with it
    falls at the left knee): declined, with both predictions in the event; with adoption
    "always" it is handed over."""
    from phasewalk.problem import Adoption, ReplanStrategy
    from phasewalk.sim import candidates

    monkeypatch.setattr(candidates, "SAGITTAL_COP_FRACTION", (0.0, 0.0))
    problem, biped, _, _ = case
    sup, reply = _push_ticks(problem, biped, ReplanStrategy.COM_SURFACE, Adoption.PREDICTED)
    assert reply is None and not sup.replans
    (event,) = sup.events
    assert "declined" in event.text and event.data["declined"] == 1.0
    keep, new = sup.last_prospects
    assert new.joint_margin < 0.1 <= keep.joint_margin
    sup, reply = _push_ticks(problem, biped, ReplanStrategy.COM_SURFACE, Adoption.ALWAYS)
    assert reply is not None and len(sup.replans) == 1 and not sup.events


def test_auto_strategy_chooses_by_predicted_prospects(case) -> None:
    """With strategy "auto" the supervisor solves keyframe (H = 1) and CoM surface (H = 1, 2)
    re-plans of the Section 7.3 push and hands over the best one that passes the checks:
    not the CoM-surface H = 1 one, which brings a joint within 0.1 rad of its limit."""
    from phasewalk.problem import Adoption, ReplanStrategy

    problem, biped, _, _ = case
    sup, reply = _push_ticks(problem, biped, ReplanStrategy.AUTO, Adoption.ALWAYS)
    assert reply is not None and len(sup.replans) == 1
    assert "chosen:" in reply.text and "com_surface (H = 1): it takes a joint" in reply.text
    assert sup.last_prospects[1].better_than(sup.last_prospects[0])


def test_sole_ankle_x_is_the_swing_curve_at_the_sole_phases() -> None:
    """The sole heights' x_Sw(s_j) (one product with a matrix read off the curve once) equals
    the swing Bézier curve evaluated at each of ``SOLE_PHASES`` (1e-12 m)."""
    from phasewalk.trajectory.algorithm2_nlp import SOLE_PHASES
    from phasewalk.trajectory.bezier_polynomials import bezier
    from phasewalk.trajectory.curves import CLEARANCE_WINDOW, swing_control_points
    from phasewalk.trajectory.sole import SoleGround

    ground = np.array([[0.0, 0.0], [0.3, 0.1], [0.6, 0.05], [0.9, 0.14]])
    rng = np.random.default_rng(3)
    for _ in range(5):
        lift = np.r_[rng.uniform(0.2, 0.4), rng.uniform(-0.1, 0.1), 0.1]
        lift_v, v_td = rng.uniform(-1.0, 1.0, 3), rng.uniform(-1.0, 1.0, 3)
        land = np.r_[rng.uniform(0.7, 0.9), rng.uniform(-0.1, 0.1), 0.14]
        dur = rng.uniform(0.05, 0.5)
        sole = SoleGround.of(ground, 0.2, 0.01, lift, lift_v, land, dur)
        assert sole is not None
        ctrl = np.array(swing_control_points(lift, lift_v, land, v_td, np.zeros(3), dur))
        want = [float(bezier(ctrl, s)[0]) for s in SOLE_PHASES]
        np.testing.assert_allclose(sole.ankle_x(v_td), want, atol=1e-12)


def test_replanned_steps_start_from_the_old_solution_and_reach_the_cold_fixed_point(
        case, monkeypatch) -> None:
    """A re-plan's steps start Algorithm 2 from the old solution of the same step (one solve
    when the sole heights do not change); they reach what the cold path (a solve without the
    sole rows, then the fixed point) reaches: touchdown velocities and curves to 1e-7, the
    same sole heights, and those heights are the solution's own (the fixed point holds)."""
    import sys

    from phasewalk.trajectory.algorithm2_nlp import SOLE_PHASES
    from phasewalk.trajectory.curves import CLEARANCE_WINDOW
    from phasewalk.trajectory.sole import SoleGround

    problem, biped, p, nom = case
    t, state = pushed_state(p, problem.push)
    res = solve_replan(p, problem.planner, problem.replanning, t, state, step=3,
                       swing_foot=nom.at(t)[0][6:9])
    fast = regenerate(nom, res.plan, biped, from_step=3, steps=2)
    module = sys.modules["phasewalk.trajectory.regeneration"]
    monkeypatch.setattr(module, "_guesses", lambda nominal: {})
    cold = regenerate(nom, res.plan, biped, from_step=3, steps=2)
    n = len(SOLE_PHASES)
    for a, b in zip(fast.steps[-2:], cold.steps[-2:], strict=True):
        assert a.index == b.index
        np.testing.assert_allclose(a.touchdown_velocity, b.touchdown_velocity, atol=1e-7)
        np.testing.assert_allclose(a.swing_control, b.swing_control, atol=1e-7)
        np.testing.assert_array_equal(a.parameters[-n:], b.parameters[-n:])
    rec = fast.steps[-1]  # step 4, from its lift-off: its sole ground, its own heights
    plan_step = next(s for s in res.plan.steps if s.index == rec.index)
    prev = fast.steps[-2]
    sole = SoleGround.of(fast.ground, biped.foot.length, problem.trajectory.sole_clearance,
                         prev.stance_ankle, prev.post_swing_velocity, rec.landing,
                         plan_step.duration, problem.trajectory.clearance, CLEARANCE_WINDOW)
    assert sole is not None
    np.testing.assert_array_equal(sole.heights(rec.touchdown_velocity), rec.parameters[-n:])


def test_replanner_warm_up_leaves_no_warm_start(case) -> None:
    """The supervisor's dry re-plan before the loop does not leak into the walk: its solver's
    first re-plan is a cold solve (same iterations and cost as a fresh solver's), the next
    one is warm (fewer iterations), and ``forget`` makes the one after cold again."""
    from phasewalk.planner import ReplanSolver
    from phasewalk.sim.supervisor import Replanner

    problem, biped, p, nom = case
    r = problem.replanning
    sup = Replanner(problem, biped, p, nom)
    (solver,) = sup._solvers.values()
    assert not solver.has_warm_start
    t, state = pushed_state(p, problem.push)
    args = (p, problem.planner, r, t, state)
    swing = nom.at(t)[0][6:9]
    cold = ReplanSolver(r.horizon, r.strategy, problem.planner.gravity).solve(
        *args, step=3, swing_foot=swing)
    first = solver.solve(*args, step=3, swing_foot=swing)
    assert (first.iterations, first.cost) == (cold.iterations, cold.cost)
    warm = solver.solve(*args, step=3, swing_foot=swing)
    assert solver.has_warm_start and warm.iterations < cold.iterations
    solver.forget()
    again = solver.solve(*args, step=3, swing_foot=swing)
    assert (again.iterations, again.cost) == (cold.iterations, cold.cost)


def test_collector_is_paused_inside_the_loop_only() -> None:
    """``collector_paused`` turns Python's cyclic collector off for the loop and back on."""
    import gc

    from phasewalk.sim.walk import collector_paused

    assert gc.isenabled()
    with collector_paused():
        assert not gc.isenabled()
    assert gc.isenabled()


def test_completed_steps_start_at_the_naive_touchdown_and_reach_the_cold_solution(
        case, monkeypatch) -> None:
    """The rest of a re-planned horizon (``complete`` with the old trajectory) by the
    generated solver's SQP (``sqpmethod``/``qrqp`` with its options, symbolic): each step
    starts from the naive touchdown velocity with its old heights and the sole heights of its
    old touchdown velocity, and is one solve of Algorithm 2 per step (from the old touchdown
    velocity step 5 took three: two diverged, then the cold start), for a +0.2 m/s push
    halfway through step 3, as are steps 5 and 6 of a four-step regeneration; it reaches the
    cold completion's solution (no old trajectory; touchdown velocities and curves 1e-6)."""
    from phasewalk.codegen import algorithm2_sqp_options
    from phasewalk.problem import Stance
    from phasewalk.trajectory import algorithm2
    from phasewalk.trajectory.algorithm2_solver import Algorithm2

    problem, biped, p, nom = case
    s3 = next(s for s in p.steps if s.index == 3)
    t = s3.t_start + 0.5 * s3.duration
    ref, dref, _ = nom.step_reference(3, t)
    state = np.r_[ref[0:3] + nom.com_offset, dref[0:3] + [0.2, 0.0, 0.0]]
    res = solve_replan(p, problem.planner, problem.replanning, t, state, step=3,
                       swing_foot=ref[6:9])
    sqp = {s: algorithm2(biped, s, "sqpmethod", algorithm2_sqp_options()) for s in Stance}
    part = regenerate(nom, res.plan, biped, from_step=3, steps=2, solver=sqp)
    calls: list[int] = []
    run = Algorithm2._run

    def counted(self, args, step):  # type: ignore[no-untyped-def]
        calls.append(step)
        return run(self, args, step)

    monkeypatch.setattr(Algorithm2, "_run", counted)
    warm = complete(part, biped, solver=sqp, previous=nom)
    assert sorted(calls) == [r.index for r in warm.steps if r.index > 4]
    calls.clear()  # the same rule in a longer regeneration (the adoption check's 4 steps)
    four = regenerate(nom, res.plan, biped, from_step=3, steps=4, solver=sqp)
    assert [c for c in calls if c > 4] == [5, 6]
    monkeypatch.setattr(Algorithm2, "_run", run)
    for a, b in zip(four.steps[-2:], warm.steps[-3:-1], strict=True):
        assert a.index == b.index
        np.testing.assert_allclose(a.swing_control, b.swing_control, atol=1e-6)
    cold = complete(part, biped, solver=sqp)
    assert [r.index for r in warm.steps] == [r.index for r in cold.steps]
    for a, b in zip(warm.steps, cold.steps, strict=True):
        np.testing.assert_allclose(a.touchdown_velocity, b.touchdown_velocity, atol=1e-6)
        np.testing.assert_allclose(a.swing_control, b.swing_control, atol=1e-6)
