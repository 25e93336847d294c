"""Algorithm 2 and the nominal trajectories of Section 6, checked against independent paths."""

from __future__ import annotations

import dataclasses
import logging

import numpy as np
import pytest

from phasewalk.exceptions import PhasewalkError, TrajectoryError, UnreachableError
from phasewalk.model import Biped, load_biped
from phasewalk.model.impact import pinocchio_impact
from phasewalk.planner import Plan, plan
from phasewalk.planner.keyframes import plan_from_state
from phasewalk.problem import HipReference, Problem, Trajectory
from phasewalk.sim.mjcf import terrain_boxes
from phasewalk.trajectory.algorithm2_nlp import SOLE_PHASES
from phasewalk.trajectory import (
    CLEARANCE_WINDOW,
    LIFT_OFF_TOLERANCE,
    NominalTrajectory,
    Touchdown,
    bezier_derivatives,
    generate,
    regenerate,
)

_LOG = logging.getLogger(__name__)

# The uneven tests pin a CoM 0.49 m above each foothold of the Section 7.2 terrain (the hip
# ~0.60 m: a hip 0.66 m up puts the stance ankle up to 0.729 m from the hip joint, out of the
# 0.7 m legs' reach); idempotent if problems/uneven_terrain.toml already uses it.
UNEVEN_COM_HEIGHT = 0.49


def _with_com_height(problem: Problem, height: float) -> Problem:
    return problem.replace(steps=tuple(dataclasses.replace(s, com_height=height)
                                       for s in problem.steps))


@pytest.fixture(scope="module")
def biped() -> Biped:
    """The bundled biped."""
    return load_biped()


@pytest.fixture(scope="module")
def uneven(uneven_problem: Problem) -> Problem:
    """The Section 7.2 terrain with a reachable CoM height."""
    return _with_com_height(uneven_problem, UNEVEN_COM_HEIGHT)


@pytest.fixture(scope="module")
def nominals(biped: Biped, flat_problem: Problem, uneven: Problem
             ) -> dict[str, tuple[Problem, NominalTrajectory, NominalTrajectory]]:
    """Optimal and naive nominal trajectories of the flat and uneven plans."""
    out = {}
    for name, problem in (("flat", flat_problem), ("uneven", uneven)):
        p = plan(problem)
        out[name] = (problem, generate(p, biped, problem.trajectory),
                     generate(p, biped, problem.trajectory, touchdown=Touchdown.NAIVE))
    return out


TERRAINS = ["flat", "uneven"]
ANKLE_SAMPLING_TOL = 1e-2
"""[m] How far the ankle may dip below its terrain-aware clearance between Algorithm 2's sole
samples (every 0.04 of the swing) on uneven ground: at the window's start, s = 0.25, before
the first sample inside it (measured 5.9 mm on ``uneven_terrain``, ≤ 5.5 mm on the rough
terrains' first runs)."""


def _swing_end(rec: object) -> tuple[np.ndarray, np.ndarray]:
    dur = rec.t_end - rec.t_start  # type: ignore[attr-defined]
    p, dp, _ = bezier_derivatives(rec.swing_control, 1.0, dur)  # type: ignore[attr-defined]
    return np.asarray(p).ravel(), np.asarray(dp).ravel()


@pytest.mark.parametrize("terrain", TERRAINS)
def test_boundary_conditions_iii_iv(nominals: dict, terrain: str) -> None:
    """(iii) each step starts with the previous post-impact swing and trunk velocities and
    (iv) the swing ankle lands on p_foot,k+1 (to 1e-8)."""
    _, nom, _ = nominals[terrain]
    for prev, rec in zip(nom.steps[:-1], nom.steps[1:], strict=True):
        _, dp, _ = nom.at(rec.t_start)
        assert np.abs(dp[6:9] - prev.post_swing_velocity).max() < 1e-8
        assert np.abs(dp[3:6] - prev.post_trunk_rate).max() < 1e-8
    for rec in nom.steps:
        p_end, _ = _swing_end(rec)
        assert np.abs(p_end - rec.landing).max() < 1e-8
        p_near, _, _ = nom.at(rec.t_end - 1e-10)
        assert np.abs(p_near[6:9] - rec.landing).max() < 1e-8


@pytest.mark.parametrize("terrain", TERRAINS)
def test_trunk_upright_after_tp_v(nominals: dict, terrain: str) -> None:
    """(v) roll = pitch = yaw = 0 (with zero rates and accelerations) for t > t_p (to 1e-8)."""
    problem, nom, _ = nominals[terrain]
    lam = problem.trajectory.upright_fraction
    for rec in nom.steps:
        assert rec.t_upright == pytest.approx(rec.t_start + lam * (rec.t_end - rec.t_start))
        for t in np.linspace(rec.t_upright + 1e-9, rec.t_end - 1e-9, 25):
            p, dp, ddp = nom.at(float(t))
            assert np.abs(np.r_[p[3:6], dp[3:6], ddp[3:6]]).max() < 1e-8


@pytest.mark.parametrize("terrain", TERRAINS)
def test_swing_clears_terrain(biped: Biped, nominals: dict, terrain: str) -> None:
    """Terrain-aware ankle clearance: at Algorithm 2's sole samples in the middle part of every
    swing (and the one after it) the ankle is ≥ the terrain under it + clearance (1e-9 m), at
    201 sampled instants of the middle part within ``ANKLE_SAMPLING_TOL``, and over the whole swing the sole's
    box (toe and heel) is ≥ the terrain under it + 0 (to 1 mm at lift-off and touchdown); the
    terrain is an independent profile, the MuJoCo engine's boxes. On flat ground this is the
    rule of one height over the highest foothold, checked exactly (1e-9 m)."""
    problem, nom, _ = nominals[terrain]
    p = nom.plan
    feet = np.array([s.foot for s in p.steps] + [p.next_foot])
    boxes = terrain_boxes(feet)
    flat = np.ptp(feet[:, 2]) == 0.0
    half = biped.foot.length / 2
    s_a, s_b = CLEARANCE_WINDOW
    worst_ankle = worst_sole = worst_sample = np.inf
    for rec in nom.steps:
        dur = rec.t_end - rec.t_start
        for s in np.linspace(s_a, s_b, 201):
            ankle = nom.at(rec.t_start + float(s) * dur)[0][6:9]
            under = max(z for a, b, z in boxes if a <= ankle[0] <= b)
            worst_ankle = min(worst_ankle, ankle[2] - under - problem.trajectory.clearance)
        for s in SOLE_PHASES:  # exactly at Algorithm 2's samples in the window (and one after)
            if s_a <= s <= s_b + (0.0 if flat else 0.04) + 1e-12:
                ankle = nom.at(rec.t_start + float(s) * dur)[0][6:9]
                under = max(z for a, b, z in boxes if a <= ankle[0] <= b)
                worst_sample = min(worst_sample,
                                   ankle[2] - under - problem.trajectory.clearance)
        for t in np.arange(rec.t_start + 0.002, rec.t_end - 0.002, 0.002):
            ankle = nom.at(float(t))[0][6:9]
            ground = max(z for a, b, z in boxes if b > ankle[0] - half and a < ankle[0] + half)
            worst_sole = min(worst_sole, ankle[2] - ground)
    assert worst_sample >= -1e-9
    assert worst_ankle >= (-1e-9 if flat else -ANKLE_SAMPLING_TOL)
    assert worst_sole > -1e-3


def test_flat_swing_touches_its_clearance(nominals: dict) -> None:
    """On flat ground the clearance row is active: over the middle part ``CLEARANCE_WINDOW`` of
    every swing the ankle's lowest point (201 samples) is the clearance above the ground, from
    above by ≤ 1e-6 m (measured 1.6e-7 m). A swing held higher than the rule asks (a wrong
    ``clearance.step_clearance``) fails here, which the ≥ checks above cannot see."""
    problem, nom, _ = nominals["flat"]
    ground = float(nom.plan.steps[0].foot[2])
    assert all(s.foot[2] == ground for s in nom.plan.steps)
    s_a, s_b = CLEARANCE_WINDOW
    for rec in nom.steps:
        dur = rec.t_end - rec.t_start
        lowest = min(float(nom.at(rec.t_start + float(s) * dur)[0][8])
                     for s in np.linspace(s_a, s_b, 201))
        assert lowest - ground - problem.trajectory.clearance == pytest.approx(0.0, abs=1e-6)


@pytest.mark.parametrize("terrain", TERRAINS)
def test_touchdown_is_downward(nominals: dict, terrain: str) -> None:
    """The swing ankle reaches the ground with ż ≤ −min_touchdown_speed (to 1e-9 m/s)."""
    problem, nom, _ = nominals[terrain]
    for rec in nom.steps:
        _, dp = _swing_end(rec)
        assert dp[2] <= -problem.trajectory.min_touchdown_speed + 1e-9
        assert rec.touchdown_velocity[2] <= -problem.trajectory.min_touchdown_speed + 1e-9


@pytest.mark.parametrize("terrain", TERRAINS)
def test_residual_matches_independent_impact(biped: Biped, nominals: dict, terrain: str) -> None:
    """Numeric IK + pinocchio impulseDynamics on the generated pre-impact outputs (hip at the
    planned CoM − δ) give a post-impact hip velocity whose distance to ṗ_CoM,k+1(ζ_k) is the
    reported residual (to 1e-8 m/s)."""
    _, nom, _ = nominals[terrain]
    p_plan: Plan = nom.plan
    for i, rec in enumerate(nom.steps):
        s = p_plan.steps[i]
        sw = np.array(s.switch_state)
        p_sw, dp_sw = _swing_end(rec)
        p = np.r_[sw[:3] - nom.com_offset, np.zeros(3), p_sw]
        dp = np.r_[sw[3:6], np.zeros(3), dp_sw]
        q, v = biped.solve_inverse_kinematics(rec.stance, p, dp, rec.stance_ankle)
        v_plus, impulse = pinocchio_impact(biped, rec.stance.other, q, v)
        jac = np.array(biped.output_map(rec.stance.other)(q, v_plus)[1])
        post = jac @ v_plus
        if i + 1 < len(p_plan.steps):
            target = np.array(p_plan.com(rec.t_end)[1]).ravel()
            assert np.abs(target - rec.target_velocity).max() < 1e-12
        else:
            target = rec.target_velocity
        assert abs(np.linalg.norm(post[:3] - target) - rec.residual) < 1e-8
        assert np.abs(post - rec.post_velocity).max() < 1e-8
        assert np.abs(impulse - rec.impulse).max() < 1e-8


def test_optimal_residual_beats_naive(nominals: dict) -> None:
    """On the uneven plan Algorithm 2's residual is ≤ the naive touchdown's on every step (to
    1e-6 m/s, the shape regularization) and smaller in sum."""
    _, nom, naive = nominals["uneven"]
    for opt, base in zip(nom.steps, naive.steps, strict=True):
        _LOG.info("step %d: residual optimal %.5f m/s, naive %.5f m/s", opt.index,
                  opt.residual, base.residual)
        assert opt.residual <= base.residual + 1e-6
    assert sum(nom.residuals) < sum(naive.residuals) - 1e-3


@pytest.mark.parametrize("terrain", TERRAINS)
def test_derivatives_match_finite_differences(nominals: dict, terrain: str) -> None:
    """Within each step ṗ and p̈ equal central differences of p and ṗ (h = 1e-6 s; to 1e-5),
    and p, ṗ are continuous across t_p (C¹ within steps, to 1e-6)."""
    _, nom, _ = nominals[terrain]
    h = 1e-6
    for rec in nom.steps:
        for t in np.linspace(rec.t_start + 1e-3, rec.t_end - 1e-3, 17):
            p0, dp0, ddp0 = nom.at(float(t))
            pp, dpp, _ = nom.at(float(t) + h)
            pm, dpm, _ = nom.at(float(t) - h)
            assert np.abs((pp - pm) / (2 * h) - dp0).max() < 1e-5
            assert np.abs((dpp - dpm) / (2 * h) - ddp0).max() < 1e-5 * max(1.0, np.abs(ddp0).max())
        a, b = nom.at(rec.t_upright - 1e-9), nom.at(rec.t_upright + 1e-9)
        assert np.abs(a[0] - b[0]).max() < 1e-6
        assert np.abs(a[1] - b[1]).max() < 1e-6


def test_outputs_function_and_stance(nominals: dict) -> None:
    """``outputs`` is [t] → [p, dp, ddp] (9 each) and at ζ_k gives step k+1's values and
    stance (hip part = Plan.com − δ to 1e-12)."""
    _, nom, _ = nominals["flat"]
    f = nom.outputs
    assert f.name_in() == ["t"] and f.name_out() == ["p", "dp", "ddp"]
    for i, rec in enumerate(nom.steps[:-1]):
        nxt = nom.steps[i + 1]
        assert nom.stance_at(rec.t_end) is nxt.stance
        p, _, _ = nom.at(rec.t_end)
        assert np.abs(p[6:9] - nxt.swing_control[:, 0]).max() < 1e-12
        assert np.abs(p[0:3] + nom.com_offset
                      - np.array(nom.plan.com(rec.t_end)[0]).ravel()).max() < 1e-12


def test_regenerate_from_a_step_keeps_earlier_steps(biped: Biped, flat_problem: Problem,
                                                    nominals: dict) -> None:
    """Re-planning from step 3 at ζ_2 with the same keyframes keeps steps 1-2 and reproduces
    steps 3.. (touchdown velocities to 1e-6 m/s)."""
    _, nom, _ = nominals["flat"]
    p0 = nom.plan
    s3 = p0.steps[2]
    kf = p0.keyframes
    sub = dataclasses.replace(kf, **{n: getattr(kf, n)[2:] for n in (
        "foot_x", "terrain_height", "apex_velocity", "com_height", "surfaces")})
    new = plan_from_state(flat_problem.planner, sub, s3.start_state, s3.t_start,
                          first_index=3, first_stance=s3.stance, first_foot_y=s3.foot[1])
    re = regenerate(nom, new, biped, from_step=3)
    assert [r.index for r in re.steps] == [r.index for r in nom.steps]
    assert re.steps[0] is nom.steps[0] and re.steps[1] is nom.steps[1]
    for a, b in zip(re.steps[2:], nom.steps[2:], strict=True):
        assert np.abs(a.touchdown_velocity - b.touchdown_velocity).max() < 1e-6
    with pytest.raises(PhasewalkError, match="from_step"):
        regenerate(nom, new, biped, from_step=4)


def test_unreachable_plan_names_the_step(biped: Biped, uneven_problem: Problem) -> None:
    """A plan whose hip is out of the legs' reach raises UnreachableError naming the step
    (hip = CoM, so the hip is where the plan puts it), and a CoM no posture reaches says so."""
    too_high = plan(_with_com_height(uneven_problem, 0.72))
    hip_is_com = dataclasses.replace(uneven_problem.trajectory, hip_reference=HipReference.COM)
    with pytest.raises(UnreachableError, match=r"step 1.*beyond the leg length"):
        generate(too_high, biped, hip_is_com)
    with pytest.raises(UnreachableError, match=r"no nominal posture has its CoM 0\.7"):
        generate(too_high, biped, uneven_problem.trajectory)


def test_impossible_clearance_names_the_step(biped: Biped, flat_problem: Problem) -> None:
    """A clearance the swing leg cannot reach raises TrajectoryError with the solver status,
    the step and the violated quantity."""
    settings = dataclasses.replace(flat_problem.trajectory, clearance=0.5)
    with pytest.raises(TrajectoryError, match=r"step 1: .*worst violation") as info:
        generate(plan(flat_problem), biped, settings)
    assert info.value.solver == "ipopt" and info.value.status


def test_trajectory_settings_are_used(nominals: dict) -> None:
    """Post-impact swing and trunk velocities respect the box bounds (ii), the lifting ankle
    does not move down faster than LIFT_OFF_TOLERANCE, and the touchdown is no flatter than
    the landing slope bound (all to 1e-8)."""
    for terrain in TERRAINS:
        problem, nom, _ = nominals[terrain]
        st: Trajectory = problem.trajectory
        for rec in nom.steps:
            assert np.abs(rec.post_swing_velocity).max() <= st.max_swing_velocity + 1e-8
            assert rec.post_swing_velocity[2] >= -LIFT_OFF_TOLERANCE - 1e-8
            assert np.abs(rec.post_trunk_rate).max() <= st.max_trunk_rate + 1e-8
            v = rec.touchdown_velocity
            assert np.hypot(v[0], v[1]) <= st.max_touchdown_slope * -v[2] + 1e-8


def test_sqpmethod_qrqp_solves_the_same_nlp(biped: Biped, nominals: dict) -> None:
    """The exposed NLP solved by sqpmethod + qrqp (warm-started near the IPOPT optimum) gives
    the IPOPT residual on every uneven step (to 1e-8 m/s)."""
    from phasewalk.trajectory import algorithm2

    problem, nom, _ = nominals["uneven"]
    for rec in nom.steps:
        a2 = algorithm2(biped, rec.stance, "sqpmethod")
        x0 = np.r_[0.9 * rec.touchdown_velocity, rec.swing_control[2, 2:5] + 0.01]
        sol, _ = a2.solve(rec.parameters, problem.trajectory, x0, step=rec.index)
        assert abs(sol.residual - rec.residual) < 1e-8
        assert set(a2.problem) == {"x", "p", "f", "g"}


def test_bad_com_offset_and_parameters_name_the_field(biped: Biped, flat_problem: Problem) -> None:
    """generate(com_offset=) and Algorithm2.parameters reject bad input with a ProblemError
    naming the field and what is allowed."""
    from phasewalk.exceptions import ProblemError
    from phasewalk.trajectory import Algorithm2

    with pytest.raises(ProblemError, match=r"com_offset.*3 finite numbers"):
        generate(plan(flat_problem), biped, flat_problem.trajectory, com_offset=[0.0, np.nan, 0])
    with pytest.raises(ProblemError, match=r"parameters com_position.*must be given"):
        Algorithm2.parameters()
    with pytest.raises(ProblemError, match=r"parameters com_position.*3 entries"):
        Algorithm2.parameters(com_position=[0.0, 1.0])


def test_rise_window_drops_by_half_the_rise(biped: Biped, nominals: dict,
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    """On uneven ground a swing's window height is the landing foothold's + clearance less half
    the rise (none on a drop: ``RISE_WINDOW_FRACTION``); against the same plan with the
    window over the landing foothold (fraction 0, an independent generation), the rises'
    swings peak lower in vertical acceleration (measured on ``uneven_terrain``'s steps 1, 3,
    6: 29.8 → 18.9, 16.7 → 12.5, 25.9 → 18.1 m/s²), every drop's swing is the same to 1e-9,
    and the (A2) residuals, touchdown and post-impact velocities are unchanged (1e-8): the
    window shapes only the swing's path. Step 2 rises 0.05 m over the 0.1 m stance patch,
    where the sole rows hold the ankle: its swing stays (30.9 m/s² both)."""
    import phasewalk.trajectory.clearance as clearance_module
    from phasewalk.trajectory.algorithm2_nlp import PARAMETERS
    from phasewalk.trajectory.sole import peak_vertical_acceleration

    problem, nom, _ = nominals["uneven"]
    names = [n for n, _ in PARAMETERS]
    at = sum(n for _, n in PARAMETERS[:names.index("clear_height")])
    monkeypatch.setattr(clearance_module, "RISE_WINDOW_FRACTION", 0.0)
    landing_window = generate(nom.plan, biped, problem.trajectory)
    rises = 0
    for rec, ref in zip(nom.steps, landing_window.steps, strict=True):
        lift_z = (nom.plan.steps[rec.index - 2].foot[2] if rec.index > 1 else 0.0)
        rise = max(0.0, rec.landing[2] - lift_z)
        clear = problem.trajectory.clearance
        assert rec.parameters[at] == pytest.approx(rec.landing[2] + clear - 0.5 * rise, abs=1e-12)
        assert ref.parameters[at] == pytest.approx(rec.landing[2] + clear, abs=1e-12)
        np.testing.assert_allclose(rec.touchdown_velocity, ref.touchdown_velocity, atol=1e-8)
        np.testing.assert_allclose(rec.post_velocity, ref.post_velocity, atol=1e-8)
        assert rec.residual == pytest.approx(ref.residual, abs=1e-8)
        dur = rec.t_end - rec.t_start
        peak = peak_vertical_acceleration(rec.swing_control, dur)
        ref_peak = peak_vertical_acceleration(ref.swing_control, dur)
        if rise > 0.0 and rec.stance_ankle[2] <= rec.landing[2]:
            rises += 1
            assert peak < ref_peak - 1.0
        elif rise > 0.0:  # over a higher stance patch the sole rows hold the ankle anyway
            assert peak < ref_peak + 1e-6
        else:
            np.testing.assert_allclose(rec.swing_control, ref.swing_control, atol=1e-9)
    assert rises == 3
