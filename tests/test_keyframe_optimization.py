"""Tests of the keyframe optimization (planner/keyframe_optimization.py, trajectory/reach.py)
and of the (A2) residual per step (trajectory/residual.py)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from phasewalk.exceptions import PhasewalkError, UnreachableError
from phasewalk.model import KNEE, Biped, load_biped
from phasewalk.planner import Plan, plan
from phasewalk.problem import Problem
from phasewalk.trajectory import generate
from phasewalk.trajectory.algorithm2_nlp import KNEE_MARGIN
from phasewalk.trajectory.reach import leg_reach, terrain_plan
from phasewalk.trajectory.residual import a2_residuals


@pytest.fixture(scope="module")
def biped() -> Biped:
    """The bundled 9-DoF biped."""
    return load_biped(None)


@pytest.fixture(scope="module")
def optimized(uneven_problem: Problem, biped: Biped) -> Plan:
    """The terrain-aware plan of problems/uneven_terrain.toml."""
    return terrain_plan(uneven_problem, biped).plan


def _jumps(p: Plan) -> list[float]:
    surf = [s.surface for s in p.steps] + [p.next_surface]
    return [(surf[k + 1][0] - s.surface[0]) * s.switch_state[3] for k, s in enumerate(p.steps)]


def test_flat_keyframes_kept_verbatim(flat_problem: Problem, biped: Biped) -> None:
    """Keyframes the legs reach without ż jumps are not changed: the plan is plan()'s."""
    tp = terrain_plan(flat_problem, biped)
    assert tp.optimization is not None and not tp.optimization.changed
    assert tp.plan.landing_instants == plan(flat_problem).landing_instants


def test_key_turns_it_off(uneven_problem: Problem, biped: Biped) -> None:
    """planner.optimize_keyframes = false takes the keyframes verbatim."""
    off = uneven_problem.replace(planner=dataclasses.replace(uneven_problem.planner,
                                                             optimize_keyframes=False))
    tp = terrain_plan(off, biped)
    assert tp.optimization is None
    assert tp.plan.landing_instants == plan(uneven_problem).landing_instants


def test_uneven_jumps_within_limit_and_reasons(uneven_problem: Problem, biped: Biped,
                                               optimized: Plan) -> None:
    """On the uneven terrain the plan's ż jumps at the switches drop from up to 0.2 m/s to
    zdot_jump_max, and the reasons name the steps whose jumps were too large."""
    limit = uneven_problem.planner.zdot_jump_max
    before = _jumps(plan(uneven_problem))
    assert max(abs(j) for j in before) > 0.19
    assert all(abs(j) <= limit + 1e-6 for j in _jumps(optimized))
    result = terrain_plan(uneven_problem, biped).optimization
    assert result is not None and result.changed
    assert any(r.startswith("step 5: ż jumps by 0.188") for r in result.reasons)
    for c in result.changes:  # within the planner's bounds
        assert uneven_problem.planner.com_height_min - 1e-9 <= c.com_height[1] \
            <= uneven_problem.planner.com_height_max + 1e-9
        assert abs(c.apex_velocity[1] - c.apex_velocity[0]) \
            <= uneven_problem.planner.apex_velocity_change + 1e-9


def test_switch_poses_within_reach_by_model_ik(uneven_problem: Problem, biped: Biped,
                                               optimized: Plan) -> None:
    """At every switch the model's IK puts both knees within their limits less the margins."""
    reach = leg_reach(biped, uneven_problem.trajectory, 0.49)
    delta = np.asarray(reach.com_offset)
    margin = uneven_problem.planner.reach_margin
    lo, hi = biped.joint_lower[KNEE] + KNEE_MARGIN, biped.joint_upper[KNEE] - KNEE_MARGIN
    for k, s in enumerate(optimized.steps):
        landing = optimized.steps[k + 1].foot if k + 1 < len(optimized.steps) \
            else optimized.next_foot
        p = np.r_[np.array(s.switch_state[:3]) - delta, np.zeros(3), landing]
        q, _ = biped.solve_inverse_kinematics(s.stance, p, np.zeros(9), np.array(s.foot))
        for knee in (q[6 + KNEE], q[9 + KNEE]):
            assert lo <= knee <= hi
            # the leg length at that knee angle, against the margin (0.35 m links)
            d = np.sqrt(2 * 0.35**2 * (1 + np.cos(knee)))
            assert d <= reach.reach_max - margin + 5e-3  # δ taken at the mean height


@pytest.mark.parametrize("jump_max, bound", [(None, 0.03), (0.05, 0.06)])
def test_a2_residual_bounded_and_below_unoptimized(uneven_problem: Problem, biped: Biped,
                                                   jump_max: float | None,
                                                   bound: float) -> None:
    """(A2) on uneven_terrain: ≤ 0.03 m/s on every step at the defaults (zdot_jump_max =
    0.02; ≤ 0.06 with 0.05), against up to ~0.2 m/s for the verbatim keyframes."""
    problem = uneven_problem if jump_max is None else uneven_problem.replace(
        planner=dataclasses.replace(uneven_problem.planner, zdot_jump_max=jump_max))
    optimized = terrain_plan(problem, biped).plan
    ours = [r.norm for r in a2_residuals(generate(optimized, biped, problem.trajectory))]
    verbatim = [r.norm for r in a2_residuals(generate(plan(problem), biped,
                                                      problem.trajectory))]
    assert max(ours) <= bound
    assert max(verbatim) > 0.15 and sum(verbatim) > 2 * sum(ours)


def test_residual_vector_is_algorithm2s(uneven_problem: Problem, biped: Biped,
                                        optimized: Plan) -> None:
    """The residual vector's norm is Algorithm 2's cost and its planned jump is the plan's."""
    nominal = generate(optimized, biped, uneven_problem.trajectory)
    for r, rec, jump in zip(a2_residuals(nominal), nominal.steps, _jumps(optimized),
                            strict=True):
        assert r.step == rec.index
        assert r.norm == pytest.approx(rec.residual, abs=1e-12)
        assert r.planned_jump[2] == pytest.approx(jump, abs=1e-12)
        assert abs(r.planned_jump[0]) < 1e-12 and abs(r.planned_jump[1]) < 1e-12


def test_unreachable_terrain_refused_naming_step(uneven_problem: Problem, biped: Biped) -> None:
    """A 0.45 m rise between footholds 3 and 4 is refused, naming a step and a leg."""
    steps = list(uneven_problem.steps)
    steps[3] = dataclasses.replace(steps[3], terrain_height=0.5)
    with pytest.raises(UnreachableError, match=r"step [34]: the (trailing|leading|swing|stance)"):
        terrain_plan(uneven_problem.replace(steps=tuple(steps)), biped)


def test_inconsistent_keyframes_still_planning_error(flat_problem: Problem,
                                                     biped: Biped) -> None:
    """Keyframes Algorithm 1 rejects (curves that do not cross) are not repaired."""
    steps = list(flat_problem.steps)
    steps[3] = dataclasses.replace(steps[3], apex_velocity=2.5)
    with pytest.raises(PhasewalkError, match=r"step 3: .*does not cross"):
        terrain_plan(flat_problem.replace(steps=tuple(steps)), biped)


def test_reach_binding_terrain_within_reach_by_model_ik(uneven_problem: Problem,
                                                        biped: Biped) -> None:
    """A 0.22 m high foothold 4 puts the verbatim switch poses out of reach; the optimized
    ones are within reach less the margin by the model's IK (knee angle → leg length)."""
    steps = list(uneven_problem.steps)
    steps[3] = dataclasses.replace(steps[3], terrain_height=0.22)
    problem = uneven_problem.replace(steps=tuple(steps))
    tp = terrain_plan(problem, biped)
    assert tp.optimization is not None
    assert any(" leg at the switch" in r and "would span" in r for r in tp.optimization.reasons)
    reach = leg_reach(biped, problem.trajectory, 0.49)
    delta = np.asarray(reach.com_offset)
    hi = reach.reach_max - problem.planner.reach_margin
    lo = reach.reach_min + problem.planner.reach_margin
    p = tp.plan
    longest = 0.0
    for k, s in enumerate(p.steps):
        landing = p.steps[k + 1].foot if k + 1 < len(p.steps) else p.next_foot
        # the NLP places the feet on the nominal lateral pattern; check that geometry
        stance_foot = np.array([s.foot[0], 0.1 if s.stance.value == "left" else -0.1, s.foot[2]])
        land = np.array([landing[0], -stance_foot[1], landing[2]])
        out = np.r_[np.array(s.switch_state[:3]) - delta, np.zeros(3), land]
        q, _ = biped.solve_inverse_kinematics(s.stance, out, np.zeros(9), stance_foot)
        for knee in (q[6 + KNEE], q[9 + KNEE]):
            d = np.sqrt(2 * 0.35**2 * (1 + np.cos(knee)))
            assert lo - 1e-6 <= d <= hi + 1e-6
            longest = max(longest, d)
    assert longest == pytest.approx(hi, abs=1e-4)  # the reach binds somewhere


def test_trailing_leg_binding_terrain_within_reach_by_model_ik(uneven_problem: Problem,
                                                               biped: Biped) -> None:
    """Foothold 4 low (−0.05 m) and foothold 5 high (0.2 m): at ζ_4 the trailing leg reaches
    back down to foothold 4 and its reach row binds; by the model's IK (knee angle → leg
    length) it is within reach less the margin, at the bound to 1e-4 m."""
    steps = list(uneven_problem.steps)
    steps[3] = dataclasses.replace(steps[3], terrain_height=-0.05)
    steps[4] = dataclasses.replace(steps[4], terrain_height=0.2)
    problem = uneven_problem.replace(steps=tuple(steps))
    tp = terrain_plan(problem, biped)
    assert tp.optimization is not None
    assert any(r.startswith("step 4: the trailing leg at the switch ζ_4 would span")
               for r in tp.optimization.reasons)
    reach = leg_reach(biped, problem.trajectory, 0.49)
    delta = np.asarray(reach.com_offset)
    hi = reach.reach_max - problem.planner.reach_margin
    s = tp.plan.steps[3]  # step 4: right stance on foothold 4, landing on foothold 5
    landing = tp.plan.steps[4].foot
    stance_foot = np.array([s.foot[0], -0.1, s.foot[2]])
    out = np.r_[np.array(s.switch_state[:3]) - delta, np.zeros(3),
                np.array([landing[0], 0.1, landing[2]])]
    q, _ = biped.solve_inverse_kinematics(s.stance, out, np.zeros(9), stance_foot)
    trailing = np.sqrt(2 * 0.35**2 * (1 + np.cos(q[9 + KNEE])))  # the right (stance) knee
    assert trailing == pytest.approx(hi, abs=1e-4)
