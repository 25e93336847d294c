"""The model and controller changes real feet need (issue 13), each against a reference."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from terrain_reference import worst_sole_clearance

from phasewalk.control import ContactLimits, Controller
from phasewalk.exceptions import ProblemError
from phasewalk.model import load_biped
from phasewalk.planner import plan
from phasewalk.problem import (
    ContactModel,
    Control,
    EngineKind,
    Stance,
    Trajectory,
    load_problem,
)
from phasewalk.trajectory import generate


@pytest.fixture(scope="module")
def uneven_nominal(problems_dir: Path):
    """Algorithm 2 on the uneven terrain."""
    pr = load_problem(problems_dir / "uneven_terrain.toml")
    biped = load_biped()
    p = plan(pr)
    return pr, biped, p, generate(p, biped, pr.trajectory)


def test_feet_have_mass_in_the_controller_model() -> None:
    """The URDF's 0.3 kg feet are in the Pinocchio model (total 38.6 kg) and in Biped.foot."""
    b = load_biped()
    assert b.foot.mass == pytest.approx(0.3) and b.foot.width == pytest.approx(0.12)
    assert b.mass == pytest.approx(38 + 2 * 0.3, abs=1e-12)


def test_sole_corners_clear_the_terrain_through_the_whole_swing(uneven_nominal) -> None:
    """Every swing of the uneven walk keeps its level sole (toe and heel included) above the
    step ground of the footholds, sampled every 2 ms (an independent profile: the MuJoCo
    terrain boxes), except within 1 mm at lift-off and touchdown."""
    pr, biped, p, nom = uneven_nominal
    assert worst_sole_clearance(p, nom, biped) > -1e-3


def test_touchdown_velocity_within_bounds(uneven_nominal) -> None:
    """Algorithm 2 lands at most max_touchdown_speed downward (1 m/s) and within the slope."""
    pr, _, _, nom = uneven_nominal
    tr = pr.trajectory
    for rec in nom.steps:
        v = rec.touchdown_velocity
        assert -tr.max_touchdown_speed - 1e-7 <= v[2] <= -tr.min_touchdown_speed + 1e-7
        assert np.hypot(v[0], v[1]) <= tr.max_touchdown_slope * -v[2] + 1e-6


def test_touchdown_bounds_are_checked() -> None:
    """min_touchdown_speed above max_touchdown_speed is rejected, naming the field."""
    with pytest.raises(ProblemError, match="min_touchdown_speed"):
        Trajectory(min_touchdown_speed=1.5, max_touchdown_speed=1.0)


def test_cop_margin_shrinks_the_enforced_sole() -> None:
    """commanded() shrinks the polygon by the margins and holds back the yaw fraction; a margin
    that leaves no sole is rejected naming control.cop_margin."""
    lim = ContactLimits(0.1, 0.06, 0.8)
    c = lim.commanded((0.01, 0.005), 0.1)
    assert (c.half_length, c.half_width) == pytest.approx((0.09, 0.055))
    force = np.array([0.0, 0.0, 300.0])
    lo, hi = c.yaw_bounds(np.zeros(3), force)
    lo0, hi0 = ContactLimits(0.09, 0.055, 0.8).yaw_bounds(np.zeros(3), force)
    assert hi == pytest.approx(0.9 * hi0) and lo == pytest.approx(0.9 * lo0)
    with pytest.raises(ProblemError, match="cop_margin"):
        lim.commanded((0.1, 0.0))


def test_load_transfer_confines_the_cop_after_touchdown(problems_dir: Path) -> None:
    """Right after a touchdown the enforced QP keeps the CoP inside 25 % of the (shrunk) sole,
    and inside the whole shrunk sole after load_transfer_time (a state that asks for more)."""
    pr = load_problem(problems_dir / "flat_terrain.toml")
    biped = load_biped()
    nom = generate(plan(pr), biped, pr.trajectory)
    first = nom.plan.steps[0]
    p, dp, ddp = nom.at(0.3)
    q, v = biped.solve_inverse_kinematics(first.stance, p, dp, np.asarray(first.foot))
    control = dataclasses.replace(pr.control, contact_model=ContactModel.ENFORCED,
                                  load_transfer_time=0.03)
    ctrl = Controller(biped, control)
    push = p.copy()
    push[0] += 0.05  # a hip error the CoP has to work for
    lim = ContactLimits.from_foot(biped.foot).commanded(control.cop_margin)
    cop = []
    for since in (0.0, 0.015, 0.1):
        ctrl.load_transfer(first.stance, since)
        sol = ctrl(first.stance, q, v, push, dp, ddp)
        cop.append(abs(sol.tau_ankle[1]) / sol.force[2])
    assert cop[0] <= 0.25 * lim.half_length + 1e-7
    assert cop[1] <= (0.25 + 0.75 * 0.5) * lim.half_length + 1e-7
    assert cop[2] > cop[0] + 1e-3 and cop[2] <= lim.half_length + 1e-7


def test_summary_reports_commanded_wrench_outside_the_sole(problems_dir: Path) -> None:
    """Under ``assumed`` from the Section 7 errors the commanded CoP leaves the sole; the
    summary's tick count and worst excess equal a direct computation from the logged
    commands (CoP x = −τ_y / f_z)."""
    from phasewalk.sim.summary import summarize
    from phasewalk.sim.walk import run_walk

    pr = load_problem(problems_dir / "flat_terrain.toml")
    walk = run_walk(pr, duration=0.1)
    r = walk.result
    s = summarize(walk)
    half = walk.biped.foot.length / 2
    cop_x = np.abs(r.tau[:, 7]) / r.force[:, 2]
    assert s.sole_outside[1] == len(r.t) and s.sole_outside[0] > 0
    assert s.sole_excess[0] == pytest.approx(max(0.0, cop_x.max() - half), abs=1e-9)
    assert "outside the sole" in s.table()
    # the ideal foot passes the commanded ankle torques and the QP's force to the ground
    np.testing.assert_allclose(r.ground_moment, r.tau[:, 6:9], atol=1e-12)
    np.testing.assert_allclose(r.command_force, r.force, rtol=1e-6, atol=1e-6)
    assert max(s.cop_gap) < 1e-6


def test_mujoco_foot_tips_under_the_paper_assumption(problems_dir: Path) -> None:
    """A physical fact: the ``assumed`` model's CoP far off the sole tips a real foot at once
    under MuJoCo (and the Pinocchio engine, whose foot cannot tip, keeps going)."""
    from phasewalk.sim.walk import run_walk

    pr = load_problem(problems_dir / "flat_terrain.toml")
    mj = pr.replace(physics=dataclasses.replace(pr.physics, engine=EngineKind.MUJOCO))
    r = run_walk(mj, duration=0.05).result
    assert not r.outcome.completed and "tips over its edge" in r.outcome.reason
    assert run_walk(pr, duration=0.05).result.outcome.completed


def test_engine_key_is_checked() -> None:
    """An unknown engine names the field and the allowed values."""
    from phasewalk.problem import problem_from_dict

    with pytest.raises(ProblemError, match="physics.engine"):
        problem_from_dict({"steps": [{"foot_x": 0.0}, {"foot_x": 0.3}],
                           "physics": {"engine": "bullet"}})


def test_controls_default_margins() -> None:
    """The defaults a real foot uses: 10 mm / 5 mm CoP margin, 10 % yaw reserve."""
    c = Control()
    assert c.cop_margin == (0.01, 0.005) and c.yaw_margin == pytest.approx(0.1)
    assert Stance.LEFT.other is Stance.RIGHT


def test_sole_ground_is_off_on_level_ground_and_exact_on_steps() -> None:
    """Level ground needs no sole rows; on a 0.1 m rise the required height is the upper
    patch's once the dilated toe reaches the riser, and the lower patch's before."""
    from phasewalk.trajectory.algorithm2_nlp import SOLE_REACH_MARGIN
    from phasewalk.trajectory.sole import SoleGround

    flat = np.array([[0.0, 0.0], [0.3, 0.0], [0.6, 0.0]])
    assert SoleGround.of(flat, 0.2, 0.01, [0, 0, 0], [0, 0, 0], [0.6, 0, 0], 0.5) is None
    step = np.array([[0.0, 0.0], [0.3, 0.1], [0.6, 0.1]])
    sole = SoleGround.of(step, 0.2, 0.0, [0, 0, 0], [0, 0, 0], [0.6, 0, 0.1], 0.5)
    assert sole is not None
    x = sole.ankle_x(np.array([0.0, 0.0, -0.5]))
    h = sole.heights(np.array([0.0, 0.0, -0.5]))
    toe = x + 0.1 + SOLE_REACH_MARGIN  # the dilation grows further by the sample spacing
    assert np.all(h[toe > 0.15] == 0.1) and np.all(h[toe + 0.1 < 0.15] == 0.0)
    assert set(np.unique(h)) <= {0.0, 0.1} and np.all(np.diff(h) >= 0.0)


def test_replanned_swing_starts_where_the_references_in_effect_are(problems_dir: Path) -> None:
    """`push_recovery` at the default 10 ms re-plan latency (Pinocchio): the regenerated
    swing starts from the references in effect when it takes over, so the swing reference
    has no jump there (its second difference over the adoption ticks stays at the curve's
    own ~0.1 mm; a re-plan started at the detection jumped 5 mm), and the re-planned foot 4
    lands within issue 13's 1 cm (13.9 mm before)."""
    from phasewalk.sim.result import EventKind
    from phasewalk.sim.summary import summarize
    from phasewalk.sim.walk import run_walk

    pr = load_problem(problems_dir / "push_recovery.toml")
    assert pr.replanning.latency == pytest.approx(0.01)
    walk = run_walk(pr)
    r = walk.result
    assert len(walk.replans) == 1 and r.outcome.completed
    adopted = next(e.time for e in r.events if e.kind is EventKind.REPLAN)
    assert adopted == pytest.approx(walk.replans[0].time + 0.01)
    i = int(np.searchsorted(r.t, adopted - 1e-9))
    swing = np.asarray(r.p_ref)[i - 3:i + 4, 6:9]
    assert np.abs(np.diff(swing, 2, axis=0)).max() < 3e-4
    s = summarize(walk, stability=False)
    assert s.landings[2].foothold_error < 0.01
    assert max(landing.foothold_error for landing in s.landings) < 0.01
