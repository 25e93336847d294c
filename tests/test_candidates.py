"""The reduced model's ranking of candidate re-plans (sim/candidates.py) against an independent
integration of the PIPM."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from phasewalk.exceptions import PhasewalkError
from phasewalk.planner import plan
from phasewalk.problem import load_problem
from phasewalk.sim.candidate_ranking import capture_residual

PROBLEM = Path(__file__).resolve().parents[1] / "problems" / "push_recovery.toml"


@pytest.fixture(scope="module")
def nominal():
    return plan(load_problem(PROBLEM))


def _switches(p, step: int, t: float, com: np.ndarray, horizon: int) -> list[np.ndarray]:
    """(x, y, ẋ, ẏ) at the switches of steps k .. k + H: ẍ = ω² (x − f) by scipy."""
    x, t0, out = np.array([com[0], com[1], com[3], com[4]]), t, []
    for s in (s for s in p.steps if step <= s.index <= step + horizon):
        w, f = s.omega, np.asarray(s.foot[:2])
        sol = solve_ivp(lambda _, z, w=w, f=f: [z[2], z[3], *(w**2 * (z[:2] - f))],
                        (t0, s.t_end), x, rtol=1e-11, atol=1e-13)
        x, t0 = sol.y[:, -1], s.t_end
        out.append(x)
    return out


def test_the_plans_own_state_has_no_residual(nominal):
    """The plan's own CoM state flows onto its own switch states (≤ 1e-6 m)."""
    s = next(s for s in nominal.steps if s.index == 3)
    t = s.t_start + 0.4 * s.duration
    p, v, _ = nominal.com_at(t)
    assert capture_residual(nominal, nominal, 3, t, np.r_[p, v], 2) < 1e-6


def test_a_push_residual_matches_integration(nominal):
    """A +0.25 m/s lateral push's residual equals the root mean square of the integrated
    switch states' distance to the plan's (relative to each foot, rates over ω), 1e-8 m."""
    s = next(s for s in nominal.steps if s.index == 3)
    t = s.t_start + 0.5 * s.duration
    p, v, _ = nominal.com_at(t)
    com = np.r_[p, v + [0.05, 0.25, 0.0]]
    got = capture_residual(nominal, nominal, 3, t, com, 2)
    steps = [s for s in nominal.steps if 3 <= s.index <= 5]
    errs = []
    for st, x in zip(steps, _switches(nominal, 3, t, com, 2), strict=True):
        ref = np.asarray(st.switch_state)
        errs += [x[0] - ref[0], (x[2] - ref[3]) / st.omega, x[1] - ref[1],
                 (x[3] - ref[4]) / st.omega]
    want = float(np.sqrt(np.mean(np.square(errs))))
    assert want > 0.01
    assert got == pytest.approx(want, abs=1e-8)


def test_missing_step_names_it(nominal):
    with pytest.raises(PhasewalkError, match="step 99"):
        capture_residual(nominal, nominal, 99, 0.0, np.zeros(6), 1)


def test_batched_landing_check_agrees_with_one_pose_per_call(nominal):
    """unreachable_landings (poses relative to their ankles, 16 per call) gives every
    candidate the verdict of unreachable_landing (each pose at its place, one per call) over
    plans whose feet are moved far enough that some poses are out of reach."""
    from phasewalk.model.biped import load_biped
    from phasewalk.sim.candidate_ranking import unreachable_landing, unreachable_landings

    problem = load_problem(PROBLEM)
    biped = load_biped(problem.urdf_path())
    rng = np.random.default_rng(3)
    plans = []
    for _ in range(23):
        steps = list(nominal.steps)
        for j in (2, 3, 4, 5):
            s = steps[j]
            sw = np.array(s.switch_state)
            sw[0:2] += rng.uniform(-0.3, 0.3, 2)
            steps[j] = dataclasses.replace(s, foot=(s.foot[0] + rng.uniform(-0.1, 0.1),
                                                    s.foot[1] + rng.uniform(-0.1, 0.1),
                                                    s.foot[2]), switch_state=tuple(sw))
        plans.append(dataclasses.replace(nominal, steps=tuple(steps)))
    delta, speed = np.array([0.0, 0.0, 0.02]), problem.trajectory.min_touchdown_speed
    one = [unreachable_landing(biped, pl, 3, 4, delta, speed) for pl in plans]
    many = unreachable_landings(biped, plans, 3, 4, delta, speed)
    assert many == one
    assert 3 < sum(w is not None for w in one) < len(one) - 3  # both verdicts occur


@pytest.mark.parametrize("phase, expect_sooner", [(0.06, False), (0.6, True)])
def test_a_quicker_steps_name_says_when_it_lands(phase, expect_sooner):
    """A quicker step's candidate is named by when its plan lands foot k+1 (its step k's end
    less t, to 5 ms): late in step 3 the time asked; early in it (the CoM 13 cm behind the
    stance ankle) foot 4 is clipped to the shortest step and Algorithm 1 lands it later, which
    the name says ("asked ... ms")."""
    import re

    from phasewalk.problem import ReplanStrategy
    from phasewalk.sim.candidates import point_foot_candidates

    problem = load_problem(PROBLEM)
    pl = plan(problem)
    s3 = next(s for s in pl.steps if s.index == 3)
    t = s3.t_start + phase * s3.duration
    p, v, _ = pl.com_at(t)
    start = np.r_[p, v] + np.array([0.0, 0.0, 0.0, 0.0, -0.29, 0.0])
    swing = np.r_[s3.foot[0] - 0.2, pl.steps[3].foot[1], s3.foot[2] + 0.05]
    errors: list[str] = []
    quick = [c for c in point_foot_candidates({}, pl, problem.planner, problem.replanning, t,
                                              start, 3, swing, True, errors)
             if c.strategy is ReplanStrategy.SWITCHING_INSTANT]
    assert quick, errors
    for c in quick:
        named = float(re.match(r"foot 4 landing in (\d+) ms", c.name).group(1))
        landing = next(s.t_end for s in c.plan.steps if s.index == 3) - t
        assert named == pytest.approx(1e3 * landing, abs=5.0)  # within 5 ms: the asked name
        assert ("asked" not in c.name) is expect_sooner
        if expect_sooner:
            assert landing < s3.t_end - t - 0.02
