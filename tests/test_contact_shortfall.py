"""What the sole cannot give of a prediction's contact demand (sim/contact_demand.py, issue 21).

The adoption check's predictions ask the stance contact for the wrench tracking the references
needs; where the ``enforced`` sole cannot give it (a centre of pressure beyond the sole, the
foot pulling on the ground) the outputs' error grows instead. Checked here against the physics
it stands for: a clipped centre of pressure under the linear inverted pendulum (scipy), a pull
the ground cannot give (Newton), and the legs' reach at a landing (the leg lengths).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from phasewalk.model.biped import load_biped
from phasewalk.model.ik import leg_geometry
from phasewalk.problem import Stance, load_problem
from phasewalk.sim.adoption import AdoptionRule
from phasewalk.sim.contact_demand import contact_ratio, contact_shortfall, lands_within_reach
from phasewalk.sim.prediction_functions import wrench_function
from phasewalk.sim.prospects import Prospect

PROBLEM = Path(__file__).resolve().parents[1] / "problems" / "push_recovery.toml"
G = 9.81


def _lipm(y0: float, v0: float, omega: float, cop: float, tau: float) -> np.ndarray:
    sol = solve_ivp(lambda _, s: [s[1], omega**2 * (s[0] - cop)], (0.0, tau), [y0, v0],
                    rtol=1e-11, atol=1e-13)
    return sol.y[:, -1]


def test_a_clipped_centre_of_pressure_costs_what_the_pendulum_loses():
    """References demanding a lateral centre of pressure 0.15 m out (f_z = m g at a CoM
    height h) on a sole that gives 0.055 m: the shortfall is the lateral velocity (and the
    drift the position) by which the inverted pendulum about the clipped centre of pressure
    falls behind the one about the demanded one, over 40 ms (first order in ωτ: the pendulum's
    own divergence, (sinh ωτ)/ωτ − 1 ≈ 0.4 %, is left out)."""
    mass, h, sole, demand, tau = 30.0, 0.7, (0.09, 0.055), 0.15, 0.04
    omega = np.sqrt(G / h)
    ts = np.linspace(0.0, tau, 201)
    fz = np.full_like(ts, mass * G)
    ankle = np.vstack([demand * fz, np.zeros_like(ts), np.zeros_like(ts)])
    force = np.vstack([np.zeros_like(ts), np.zeros_like(ts), fz])
    dv, drift = contact_shortfall(ts, ankle, force, sole, 0.8, mass, np.full_like(ts, h))
    # the CoM at the ankle, at rest: the demanded and the clipped pendulums
    want = _lipm(0.0, 0.0, omega, -demand, tau) - _lipm(0.0, 0.0, omega, -sole[1], tau)
    assert dv == pytest.approx(want[1], rel=0.01)
    assert drift == pytest.approx(want[0], rel=0.01)
    # within the sole: nothing short
    inside = np.vstack([0.05 * fz, np.zeros_like(ts), np.zeros_like(ts)])
    assert contact_shortfall(ts, inside, force, sole, 0.8, mass, np.full_like(ts, h)) == (0.0, 0.0)


def test_a_pull_the_ground_cannot_give_is_a_vertical_velocity_error():
    """References demanding f_z = −200 N for 30 ms (the foot would pull on the ground): the
    ground gives 0, and the CoM's vertical velocity falls behind by F τ / m (Newton)."""
    mass, tau = 30.0, 0.03
    ts = np.linspace(0.0, tau, 31)
    force = np.vstack([np.zeros_like(ts), np.zeros_like(ts), np.full_like(ts, -200.0)])
    dv, drift = contact_shortfall(ts, np.zeros((3, len(ts))), force, (0.09, 0.055), 0.8, mass,
                           np.full_like(ts, 0.7))
    assert dv == pytest.approx(200.0 * tau / mass, rel=1e-9)
    assert drift == pytest.approx(0.5 * 200.0 / mass * tau**2, rel=1e-9)


def test_a_clipped_sagittal_centre_of_pressure_costs_what_the_pendulum_loses():
    """The sagittal twin of the lateral case: references demanding a centre of pressure 0.15 m
    ahead of the ankle (the moment about y, M_y = −x f_z) on a sole that reaches 0.09 m
    forward: the shortfall is what the sagittal inverted pendulum about the clipped centre of
    pressure loses against the demanded one over 40 ms (scipy), the lateral reach unused."""
    mass, h, sole, demand, tau = 30.0, 0.7, (0.09, 0.055), 0.15, 0.04
    omega = np.sqrt(G / h)
    ts = np.linspace(0.0, tau, 201)
    fz = np.full_like(ts, mass * G)
    ankle = np.vstack([np.zeros_like(ts), -demand * fz, np.zeros_like(ts)])
    force = np.vstack([np.zeros_like(ts), np.zeros_like(ts), fz])
    dv, drift = contact_shortfall(ts, ankle, force, sole, 0.8, mass, np.full_like(ts, h))
    want = _lipm(0.0, 0.0, omega, -demand, tau) - _lipm(0.0, 0.0, omega, -sole[0], tau)
    assert dv == pytest.approx(want[1], rel=0.01)
    assert drift == pytest.approx(want[0], rel=0.01)


def test_a_force_beyond_the_friction_cone_is_a_horizontal_velocity_error():
    """References demanding a horizontal force of 0.9 m g at f_z = m g for 30 ms on μ = 0.8:
    the cone gives 0.8 m g, and the CoM's horizontal velocity falls behind by
    (0.9 − 0.8) g τ (Newton), whichever horizontal direction the force points in; within the
    cone nothing is short."""
    mass, tau, mu = 30.0, 0.03, 0.8
    ts = np.linspace(0.0, tau, 31)
    fz = np.full_like(ts, mass * G)
    for angle in (0.0, 0.7, 2.5):
        f_xy = 0.9 * mass * G
        force = np.vstack([np.full_like(ts, f_xy * np.cos(angle)),
                           np.full_like(ts, f_xy * np.sin(angle)), fz])
        dv, drift = contact_shortfall(ts, np.zeros((3, len(ts))), force, (0.09, 0.055), mu,
                                      mass, np.full_like(ts, 0.7))
        assert dv == pytest.approx(0.1 * G * tau, rel=1e-9)
        assert drift == pytest.approx(0.5 * 0.1 * G * tau**2, rel=1e-9)
    inside = np.vstack([np.full_like(ts, 0.7 * mass * G), np.zeros_like(ts), fz])
    assert contact_shortfall(ts, np.zeros((3, len(ts))), inside, (0.09, 0.055), mu, mass,
                             np.full_like(ts, 0.7)) == (0.0, 0.0)


def test_the_contact_ratio_is_the_centre_of_pressure_of_point_forces_over_the_sole():
    """Two vertical point forces on the sole and a horizontal one at the ankle, summed into the
    ankle wrench (M = Σ r × f): the ratio is the largest of |CoP_x| / reach_x, |CoP_y| /
    reach_y (the CoP the force-weighted mean of the points) and ‖f_xy‖ / (μ f_z); a foot that
    pulls anywhere is inf; no samples ask nothing."""
    sole, mu = (0.09, 0.055), 0.8
    rng = np.random.default_rng(3)
    for _ in range(20):
        pts = np.c_[rng.uniform(-0.12, 0.12, 2), rng.uniform(-0.07, 0.07, 2), np.zeros(2)]
        fz = rng.uniform(50.0, 300.0, 2)
        forces = np.c_[np.zeros(2), np.zeros(2), fz]
        f_xy = rng.uniform(-150.0, 150.0, 2)
        moment = np.sum(np.cross(pts, forces), axis=0)
        total = forces.sum(axis=0) + np.r_[f_xy, 0.0]
        cop = (pts * fz[:, None]).sum(axis=0) / fz.sum()
        want = max(abs(cop[0]) / sole[0], abs(cop[1]) / sole[1],
                   np.hypot(*f_xy) / (mu * fz.sum()))
        got = contact_ratio(moment[:, None], total[:, None], sole, mu)
        assert got == pytest.approx(want, rel=1e-12)
    pull = np.array([[0.0, 0.0], [0.0, 0.0], [300.0, -1.0]])
    assert contact_ratio(np.zeros((3, 2)), pull, sole, mu) == float("inf")
    assert contact_ratio(np.zeros((3, 0)), np.zeros((3, 0)), sole, mu) == 0.0


def test_a_landing_with_drift_beyond_the_legs_length_is_out_of_reach():
    """A pre-impact pose with the landing ankle 1 cm inside the leg's full length (thigh +
    shank, read from the URDF) below the hip joint: within reach with 5 mm of drift, out of
    reach with 15 mm."""
    problem = load_problem(PROBLEM)
    biped = load_biped(problem.urdf_path())
    stance, swing_side = Stance.LEFT, Stance.RIGHT  # the right leg swings
    geo = leg_geometry(biped, swing_side)
    full = geo.thigh + geo.shank
    hip = np.array([0.0, 0.0, 0.7])
    # the swing hip joint in the trunk frame (level trunk): the ankle right below it
    joint = hip + np.asarray(geo.hip_offset)
    swing = joint - np.array([0.0, 0.0, full - 0.01])
    stance_ankle = np.array([0.0, -swing[1], swing[2] + 0.25])  # a bent stance leg
    p = np.r_[hip, np.zeros(3), swing]
    zero = np.zeros(9)
    fn = wrench_function(biped, stance, 1)
    assert np.all(np.isfinite(np.asarray(fn(p[:, None], zero[:, None], zero[:, None],
                                            stance_ankle))))
    assert lands_within_reach(fn, p, zero, zero, stance_ankle, 0.005)
    assert not lands_within_reach(fn, p, zero, zero, stance_ankle, 0.015)


def _p(short: float = 0.0, capture: float = 0.25) -> Prospect:
    return Prospect(0.3, 0.02, 100.0, 40.0, 3.0, np.inf, 0.5, 1.0, short, capture)


def test_a_handover_the_sole_cannot_stop_is_vetoed():
    """A candidate whose references leave more CoM velocity error than the plan in effect's
    by more than the sole can stop, ω (W/2 − m_y), is vetoed with the numbers; one within it
    is not; the veto can be switched off."""
    rule = AdoptionRule()
    keep = _p(short=0.06)
    why = rule.veto(_p(), _p(short=0.40), keep, keep)
    assert why is not None and "0.400 m/s" in why and "0.060" in why and "0.250 m/s" in why
    assert rule.veto(_p(), _p(short=0.30), keep, keep) is None
    assert AdoptionRule(contact_veto=False).veto(_p(), _p(short=0.40), keep, keep) is None
