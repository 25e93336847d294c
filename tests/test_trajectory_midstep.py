"""A mid-step ``regenerate`` (re-planning inside step k): C¹ at the re-planning time and the
swing clearance rule of :mod:`phasewalk.trajectory.nominal` (lift-off terrain of the foothold
left, clearance only over the remaining part of the middle of the swing)."""

from __future__ import annotations

import numpy as np
import pytest

from phasewalk.model import Biped, load_biped
from phasewalk.planner import Plan, plan, pushed_state, solve_replan
from phasewalk.problem import Problem, ReplanStrategy, load_problem
from phasewalk.trajectory import (
    CLEARANCE_WINDOW,
    PARAMETERS,
    NominalTrajectory,
    bezier_derivatives,
    generate,
    regenerate,
)
from phasewalk.trajectory.nominal import partial_clearance


@pytest.fixture(scope="module")
def push(problems_dir) -> tuple[Problem, Biped, Plan, NominalTrajectory]:
    """The push problem, the robot, its plan and nominal outputs."""
    problem = load_problem(problems_dir / "push_recovery.toml")
    biped = load_biped(problem.urdf_path())
    p = plan(problem)
    return problem, biped, p, generate(p, biped, problem.trajectory)


def _param(rec, name: str) -> np.ndarray:
    i = 0
    for n, size in PARAMETERS:
        if n == name:
            return rec.parameters[i:i + size]
        i += size
    raise KeyError(name)


def _regenerate_at(push, t: float, jump: float):
    problem, biped, p, nom = push
    pos, vel, _ = p.com_at(t)
    state = np.r_[pos, np.asarray(vel) + np.array([jump, 0.0, 0.0])]
    res = solve_replan(p, problem.planner, problem.replanning, t, state, step=3,
                 swing_foot=nom.at(t)[0][6:9])
    return nom, regenerate(nom, res.plan, biped, from_step=3)


@pytest.mark.parametrize("phase, jump", [(0.4, 0.05), (0.8618, 0.2)])
def test_midstep_regenerate_is_c1_and_clears_as_specified(push, phase: float, jump: float
                                                          ) -> None:
    """p, and ṗ of the trunk and swing, are continuous at the re-planning time (1e-9; the hip
    velocity jumps by the push, the new plan passes through the pushed state); the first regenerated step uses
    the lift-off foothold's terrain and the remaining part of the middle window (or, past it,
    no clearance: only no dip below the end points by more than the clearance)."""
    problem, _, p, _ = push
    s3 = p.steps[2]
    t = s3.t_start + phase * s3.duration
    nom, new = _regenerate_at(push, t, jump)
    before, after = nom.at(t - 1e-12), new.at(t)
    assert np.abs(before[0] - after[0]).max() < 1e-9
    assert np.abs(before[1][3:9] - after[1][3:9]).max() < 1e-9  # trunk and swing: C¹
    assert after[1][0] - before[1][0] == pytest.approx(jump, abs=1e-9)  # hip: the pushed state
    rec = next(r for r in new.steps if r.index == 3)
    assert rec.t_start == pytest.approx(t)
    zeta_prev, rest = s3.t_start, rec.t_end - t
    whole = rec.t_end - zeta_prev
    lo, hi = (min(max((zeta_prev + w * whole - t) / rest, 0.0), 1.0) for w in CLEARANCE_WINDOW)
    clear = float(_param(rec, "clear_height")[0])
    window = tuple(_param(rec, "clearance_window"))
    lift_terrain = p.steps[1].foot[2]  # foot k−1 = step 2's stance foot
    start_z = nom.at(t)[0][8]
    if hi - lo > 1e-3:
        assert window == pytest.approx((lo, hi))
        assert clear == pytest.approx(max(lift_terrain, s3.foot[2], rec.landing[2])
                                      + problem.trajectory.clearance)
        assert clear < start_z + 1e-9  # not above where the ankle already is
    else:  # past the middle of the swing: late in the swing only the touchdown matters
        assert window == (0.0, 1.0)
        assert clear == pytest.approx(min(start_z, rec.landing[2]) - problem.trajectory.clearance)
    s = np.linspace(window[0], window[1], 41)
    z = [float(np.asarray(bezier_derivatives(rec.swing_control, x, rest)[0])[2]) for x in s]
    assert min(z) >= clear - 1e-9


def test_partial_clearance_at_the_step_boundary_is_the_full_rule() -> None:
    """Re-generating at ζ_{k−1} itself gives the whole-step window and clearance."""
    clear, window = partial_clearance(1.0, 1.0, 1.5, 0.1, 0.05, np.array([0.3, 0.0, 0.14]),
                                      0.1, 0.05)
    assert window == pytest.approx(CLEARANCE_WINDOW) and clear == pytest.approx(0.19)
