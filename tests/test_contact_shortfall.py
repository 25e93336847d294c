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
from phasewalk.sim.contact_demand import contact_shortfall, lands_within_reach
from phasewalk.sim.prospects import Prospect, _wrench_function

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
    assert drift == pytest.approx(0.5 * 200.0 / mass * tau**2, rel=1e-3)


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
    fn = _wrench_function(biped, stance, 1)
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
