"""The adoption check's cheaper order (sim/candidate_check.py ``CandidateCheck._staged``): a
partial regeneration carried on (trajectory.extend) against one regeneration, the check's old
starts against the re-plan's, the contact veto's numbers of step k alone against the whole
window's, and the staged check's decisions against the eager check's on pushes of step 3 (the
re-plan bench's event set)."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

from phasewalk.model import load_biped
from phasewalk.planner import plan
from phasewalk.problem import Problem, load_problem
from phasewalk.sim.adoption import DEFAULT_RULE, AdoptionRule
from phasewalk.sim.prospects import predict
from phasewalk.sim.reference import StepReference, TickState
from phasewalk.sim.walk import Replanner
from phasewalk.trajectory import complete, extend, generate, regenerate


@pytest.fixture(scope="module")
def case(problems_dir):
    """The push problem, its robot and nominal trajectory."""
    problem: Problem = load_problem(problems_dir / "push_recovery.toml")
    biped = load_biped(problem.urdf_path())
    return problem, biped, generate(plan(problem), biped, problem.trajectory)


def _pushed(case, jump: tuple[float, float], phase: float, staged: bool = True,
            rule: AdoptionRule = DEFAULT_RULE, built=None) -> Replanner:
    """A default supervisor fed the re-plan bench's ticks of step 3 (Pinocchio-IK states of the
    reference, the last one with the CoM velocity jump) at ``phase`` of the step; ``built``
    is called once it is built, before the ticks."""
    problem, biped, nominal = case
    s3 = next(s for s in nominal.plan.steps if s.index == 3)
    sup = Replanner(problem, biped, nominal.plan, nominal, rule=rule)
    sup._path.staged = staged
    if built is not None:
        built()
    dt = problem.simulation.control_period
    t_push = s3.t_start + phase * s3.duration
    for i in range(4):
        t = t_push + (i - 3) * dt
        rp, rdp, _ = nominal.step_reference(3, t)
        q, v = biped.solve_inverse_kinematics(s3.stance, rp, rdp, np.asarray(s3.foot))
        v = v.copy()
        if i == 3:
            v[0:2] += jump
        sup(TickState(t, q, v, 3, s3.stance))
    return sup


def _checked(case, jump, phase, monkeypatch):
    """The candidates the staged check takes at a bench push (each from its adoption
    instant), and the measured state (t, q, v) of the push tick."""
    from phasewalk.sim.candidate_check import from_adoption
    from phasewalk.sim.replan_path import ReplanPath

    seen = []
    inner = ReplanPath._staged

    def spy(self, cand, nominal, n_first, adopt, args, keep_refs):
        seen.append((from_adoption(cand.plan, adopt), cand, args[1:4]))
        return inner(self, cand, nominal, n_first, adopt, args, keep_refs)

    monkeypatch.setattr(ReplanPath, "_staged", spy)
    _pushed(case, jump, phase)
    monkeypatch.undo()
    return seen


@pytest.mark.parametrize("guessed", [2, 4])
def test_an_extended_partial_regeneration_is_the_full_one(case, monkeypatch, guessed) -> None:
    """Step 3 regenerated alone and extended to four steps gives the records of one
    regeneration of four steps (the same solves: touchdown velocities, swing and trunk
    curves bit for bit), and completes to the same whole horizon; with the re-plan's starts
    (k, k+1 at the old solutions) and the check's (all four)."""
    problem, biped, nominal = case
    new = _checked(case, (0.0, 0.25), 0.3, monkeypatch)[0][0]
    one = regenerate(nominal, new, biped, from_step=3, steps=4, guessed=guessed)
    part = regenerate(nominal, new, biped, from_step=3, steps=1, guessed=guessed)
    assert [r.index for r in part.steps][-1] == 3
    ext = extend(part, nominal, biped, steps=4, guessed=guessed)
    assert [r.index for r in ext.steps] == [r.index for r in one.steps]
    assert extend(ext, nominal, biped, steps=4, guessed=guessed) is ext
    for a, b in zip(ext.steps, one.steps, strict=True):  # the same solves: bit for bit
        np.testing.assert_array_equal(a.touchdown_velocity, b.touchdown_velocity)
        np.testing.assert_array_equal(a.swing_control, b.swing_control)
        np.testing.assert_array_equal(a.trunk_control, b.trunk_control)
    full_a = complete(ext, biped, previous=nominal)
    full_b = complete(one, biped, previous=nominal)
    for a, b in zip(full_a.steps, full_b.steps, strict=True):
        np.testing.assert_allclose(a.touchdown_velocity, b.touchdown_velocity, atol=1e-10)


def test_the_checks_old_starts_reach_the_replans_optimum(case, monkeypatch) -> None:
    """A checked candidate's four steps regenerated with every step started at the old
    solution (``CHECK_GUESSED``) and with the re-plan's starts (k, k+1 there, the later ones
    from the naive touchdown velocity) reach the same solutions: touchdown velocities 1e-7
    m/s, swing curves 1e-7 m (IPOPT's tolerance); a different start, not the same solve."""
    from phasewalk.sim.candidate_check import CHECK_GUESSED
    from phasewalk.trajectory.regeneration import GUESSED_VELOCITIES

    problem, biped, nominal = case
    assert CHECK_GUESSED > GUESSED_VELOCITIES
    for new, *_ in _checked(case, (0.0, 0.25), 0.3, monkeypatch)[:2]:
        old = regenerate(nominal, new, biped, from_step=3, steps=4)
        check = regenerate(nominal, new, biped, from_step=3, steps=4, guessed=CHECK_GUESSED)
        for a, b in zip(check.steps, old.steps, strict=True):
            np.testing.assert_allclose(a.touchdown_velocity, b.touchdown_velocity, atol=1e-7)
            np.testing.assert_allclose(a.swing_control, b.swing_control, atol=1e-7)


def test_the_contact_numbers_are_those_of_step_k(case, monkeypatch) -> None:
    """A candidate's references alone predicted over step k only and over steps k .. k + 3:
    the contact veto's numbers (shortfall, demand ratio, what the sole can stop, the landing
    drift) are the same to 1e-12, and the margins over step k are no smaller than over the
    window (a minimum over fewer samples)."""
    problem, biped, nominal = case
    new, cand, (t, q, v) = next(c for c in _checked(case, (0.0, 0.25), 0.9, monkeypatch)
                                if not c[1].on_sole)
    first = regenerate(nominal, new, biped, from_step=3, steps=4)
    ref = StepReference(first, new)
    args = (3, t, q, v)
    kw = dict(com_offset=nominal.com_offset, rollout=False, error=False)
    k_only = predict(biped, problem.control, new, ref, *args, 0, **kw)
    window = predict(biped, problem.control, new, ref, *args, 3, **kw)
    assert window.contact_shortfall > 0.2  # the push that the contact veto declines
    for name in ("contact_shortfall", "contact_ratio", "sole_capture", "landing_drift"):
        assert getattr(k_only, name) == pytest.approx(getattr(window, name), abs=1e-12)
    for name in ("joint_margin", "cop_margin", "friction_margin", "torque_margin"):
        assert getattr(k_only, name) >= getattr(window, name)
    assert k_only.torque_ratio <= window.torque_ratio


@pytest.mark.parametrize("jump, phase, cop_veto", [((0.0, 0.25), 0.9, 10.0),
                                                   ((0.0, -0.2), 0.9, 10.0),
                                                   ((0.0, 0.25), 0.9, 0.0),
                                                   ((0.0, 0.25), 0.3, 10.0)])
def test_the_staged_check_makes_the_eager_decision(case, jump, phase, cop_veto) -> None:
    """On bench pushes (three declined by the contact veto, one of them with a candidate on
    the sole vetoed for its centre of pressure, one with every candidate on the sole whose
    centre of pressure leaves it vetoed for that, ``cop_veto = 0``, before the contact veto;
    one adopted) the staged check leaves the same events (declines with every reason and the
    numbers in it; the data block the same but for the ``_new`` numbers of a decline whose
    candidates were all vetoed, which are the last candidate predicted over the whole window,
    an earlier one when staged) and hands over the same plan as the check that solves every
    candidate over all its steps first."""
    rule = dataclasses.replace(DEFAULT_RULE, cop_veto=cop_veto)
    staged = _pushed(case, jump, phase, True, rule)
    eager = _pushed(case, jump, phase, False, rule)
    assert [e.text for e in staged.events] == [e.text for e in eager.events]
    for e, f in zip(staged.events, eager.events, strict=True):
        mine = {k: v for k, v in e.data.items() if not k.endswith("_new")}
        assert mine == {k: v for k, v in f.data.items() if not k.endswith("_new")}
        if "best " in e.text:  # a candidate passed the vetoes: its numbers are the same
            assert e.data == f.data
    a, b = staged.pending, eager.pending
    if phase == 0.9:
        assert a is None and b is None
        assert staged.events and "declined" in staged.events[-1].text
        assert "sole cannot give" in staged.events[-1].text
        if cop_veto == 0.0:  # the candidate on the sole: its centre of pressure
            first = staged.events[-1].text.split("; ")[0]
            assert "on the sole (u =" in first and "centre of pressure is predicted" in first
    else:
        assert a is not None and b is not None
        assert a.record.plan == b.record.plan
        wall = r"wall time [0-9.]+ ms to steps [0-9-]+, [0-9.]+ ms for the rest"
        assert re.sub(wall, "", a.first.text) == re.sub(wall, "", b.first.text)
        assert "chosen:" in a.first.text


def test_an_event_builds_no_prediction_function(case, monkeypatch) -> None:
    """The supervisor builds every prediction map before the loop (``PredictionFunctions.
    prepare``): with the generated sample twins (maps kept on the supervisor's
    PredictionFunctions), a declined push whose check re-checks a pre-impact pose for reach
    (one sample) adds no map during its event."""
    import phasewalk.sim.prospects as pros
    from phasewalk.codegen import c_compiler
    from phasewalk.sim.prospects import generated_samples
    from phasewalk.sim.replan_record import Solvers

    if c_compiler() is None:
        pytest.skip("no C compiler")
    problem, biped, nominal = case
    calls = []
    inner = pros.lands_within_reach

    def counted(*args: object) -> bool:
        calls.append(1)
        return inner(*args)

    monkeypatch.setattr(pros, "lands_within_reach", counted)
    sup = Replanner(problem, biped, nominal.plan, nominal,
                    solvers=Solvers(prospects=generated_samples(biped)))
    maps = sup._path.prediction._maps
    before = set(maps)
    s3 = next(s for s in nominal.plan.steps if s.index == 3)
    t_push = s3.t_start + 0.9 * s3.duration
    calls.clear()
    for i in range(4):
        t = t_push + (i - 3) * problem.simulation.control_period
        rp, rdp, _ = nominal.step_reference(3, t)
        q, v = biped.solve_inverse_kinematics(s3.stance, rp, rdp, np.asarray(s3.foot))
        v = v.copy()
        if i == 3:
            v[1] += 0.25
        sup(TickState(t, q, v, 3, s3.stance))
    assert sup.events and "declined" in sup.events[-1].text
    assert calls  # the one-sample map was used in the event
    assert set(maps) == before


def test_the_check_takes_the_supervisors_prediction_of_the_plan_in_effect(case, monkeypatch
                                                                          ) -> None:
    """A push R admits but the plan in effect is predicted to fail on (+0.15 m/s lateral at 30 %
    of step 3, ``supervisor.doomed``): the supervisor predicts the plan in effect once, the
    check takes that prospect instead of predicting it again (one prediction of it in the
    check: its references alone), and the re-plan adopted and its text are those of the check
    that predicts it itself."""
    import phasewalk.sim.candidate_check as cc
    from phasewalk.sim.replan_path import ReplanPath

    problem, biped, nominal = case
    calls = []
    inner = cc.predict

    def counted(biped_, control, plan_, *args, **named):
        if plan_ is nominal.plan:
            calls.append(named.get("rollout", True))
        return inner(biped_, control, plan_, *args, **named)

    monkeypatch.setattr(cc, "predict", counted)
    reused = _pushed(case, (0.0, 0.15), 0.3)
    assert calls == [False]  # the references alone; the roll-out is the supervisor's
    monkeypatch.setattr(ReplanPath, "judged", property(lambda _: None, lambda *_: None))
    calls.clear()
    own = _pushed(case, (0.0, 0.15), 0.3)
    assert calls == [True, False]
    a, b = reused.pending, own.pending
    assert a is not None and b is not None and a.record.plan == b.record.plan
    wall = r"wall time [0-9.]+ ms to steps [0-9-]+, [0-9.]+ ms for the rest"
    assert re.sub(wall, "", a.first.text) == re.sub(wall, "", b.first.text)
