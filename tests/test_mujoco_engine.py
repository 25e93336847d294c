"""The MuJoCo engine against Pinocchio: model parity, the stance-ankle moment, a short walk.

With the ankle angles at 0 the MuJoCo feet are rigid with the shanks as in the Pinocchio model,
so kinematics, M and h of phasewalk's 12 coordinates must agree to rounding (the principal
12×12 block of MuJoCo's 18×18 M is the mass matrix with the ankles locked; MuJoCo's bias with
zero ankle rates restricted to the 12 coordinates is h).
"""

from __future__ import annotations

import dataclasses
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from model_fixtures import pin_mass_matrix, random_states
from phasewalk.model import load_biped
from phasewalk.model.contact import pinocchio_stance_dynamics
from phasewalk.model.layout import BipedFrame
from phasewalk.problem import ContactModel, EngineKind, InitialError, Stance, load_problem
from phasewalk.sim.mjcf import MjcfOptions, terrain_boxes
from phasewalk.sim.mujoco_engine import MujocoEngine, MujocoSettings

TOL = 1e-8
FEET = np.array([[0.0, 0.1, 0.0], [0.3, -0.1, 0.1], [0.6, 0.1, 0.05]])


@pytest.fixture(scope="module")
def engine() -> MujocoEngine:
    """The bundled biped's MuJoCo engine on a three-foothold terrain."""
    return MujocoEngine(load_biped(), FEET, MjcfOptions())


def _set(engine: MujocoEngine, q: np.ndarray, v: np.ndarray) -> None:
    d = engine.data
    d.qpos[:] = 0.0
    d.qvel[:] = 0.0
    d.qpos[engine.qpos_idx] = q
    d.qvel[engine.dof_idx] = v
    mujoco.mj_forward(engine.model, d)


def test_kinematics_match_pinocchio(engine: MujocoEngine) -> None:
    """Ankle points, trunk pose and whole-body CoM at 50 random states."""
    biped = load_biped()
    data = biped.model.createData()
    for q, v in random_states(biped):
        _set(engine, q, v)
        pin.forwardKinematics(biped.model, data, q)
        pin.updateFramePlacements(biped.model, data)
        for side in Stance:
            ref = data.oMf[biped.frame_id(BipedFrame.ankle(side))].translation
            assert np.abs(engine.data.site_xpos[engine.site[side]] - ref).max() < TOL
        trunk = engine.model.body("trunk").id
        ref = data.oMf[biped.frame_id(BipedFrame.HIP)]
        assert np.abs(engine.data.xpos[trunk] - ref.translation).max() < TOL
        assert np.abs(engine.data.xmat[trunk].reshape(3, 3) - ref.rotation).max() < TOL
        com = pin.centerOfMass(biped.model, data, q)
        assert np.abs(engine.data.subtree_com[trunk] - com).max() < TOL


def test_mass_matrix_and_bias_match_pinocchio(engine: MujocoEngine) -> None:
    """M(q) and h(q, v) of the 12 coordinates at 50 random states."""
    biped = load_biped()
    data = biped.model.createData()
    full = np.zeros((engine.model.nv, engine.model.nv))
    idx = engine.dof_idx
    for q, v in random_states(biped):
        _set(engine, q, v)
        mujoco.mj_fullM(engine.model, engine.data, full)
        assert np.abs(full[np.ix_(idx, idx)] - pin_mass_matrix(biped, q)).max() < TOL
        h = pin.nonLinearEffects(biped.model, data, q, v)
        assert np.abs(engine.data.qfrc_bias[idx] - h).max() < TOL


def _massless_feet_urdf(tmp_path: Path) -> Path:
    tree = ET.parse(load_biped().urdf)
    for link in tree.getroot().findall("link"):
        if link.get("name") in ("left_ankle", "right_ankle"):
            inertial = link.find("inertial")
            if inertial is not None:
                link.remove(inertial)
    out = tmp_path / "massless_feet.urdf"
    tree.write(out)
    return out


@pytest.mark.parametrize("stance", list(Stance))
def test_stance_ankle_moment_sign_and_frame(tmp_path: Path, stance: Stance) -> None:
    """With the stance foot held (its six velocities constrained to 0 in MuJoCo's KKT system),
    the engine's stance-ankle couple (MuJoCo's τ_j = −a_j·τ_ankle on the ankle hinges)
    gives the accelerations of Pinocchio's stance dynamics under the same (τ, τ_ankle). The
    held foot's mass does not move; the swing foot's free ankle hinges would decouple its rotation from the shank, so
    its mass is made negligible (1e-11 kg) here and the Pinocchio side has massless feet."""
    reference = load_biped(_massless_feet_urdf(tmp_path))
    rng = np.random.default_rng(3)
    engine = MujocoEngine(load_biped(), FEET, MjcfOptions(), MujocoSettings(0.0, 0.0))
    m, d = engine.model, engine.data
    m.body_mass[engine.foot_body[stance.other]] = 1e-11
    m.body_inertia[engine.foot_body[stance.other]] = 1e-14
    jac = np.zeros((6, m.nv))
    full = np.zeros((m.nv, m.nv))
    for q, v in random_states(reference, 10):
        _set(engine, q, v)
        # level the held foot: ankle angles such that it is not rotating with the shank
        engine.reset(0.0, q, v, stance, np.zeros(3))
        d.qvel[engine.ankle_dof[stance]] = 0.0
        mujoco.mj_forward(m, d)
        # the held foot: its ankle rates make its angular velocity zero, its point is pinned
        mujoco.mj_jacBody(m, d, jac[:3], jac[3:], engine.foot_body[stance])
        tau, tau_ankle = rng.uniform(-50, 50, 6), rng.uniform(-30, 30, 3)
        # the foot's twist must be zero with zero velocity: set ankle rates accordingly
        cols = engine.ankle_dof[stance]
        others = np.setdiff1d(np.arange(m.nv), cols)
        d.qvel[cols] = np.linalg.solve(jac[3:, cols], -jac[3:, others] @ d.qvel[others])
        mujoco.mj_forward(m, d)
        mujoco.mj_jacBody(m, d, jac[:3], jac[3:], engine.foot_body[stance])
        mujoco.mj_fullM(m, d, full)
        engine._hold(tau, tau_ankle)  # the engine's own inputs (swing servo off) ...
        engine._servo(stance.other)
        gen = d.qfrc_applied.copy()
        for b in range(m.nbody):  # ... as MuJoCo maps body wrenches to generalized forces
            mujoco.mj_applyFT(m, d, d.xfrc_applied[b, :3].copy(), d.xfrc_applied[b, 3:].copy(),
                              d.xipos[b].copy(), b, gen)
        # J̇ v of the held foot (point and rotation), from MuJoCo's Jacobian derivative
        jdot = np.zeros((6, m.nv))
        mujoco.mj_jacDot(m, d, jdot[:3], jdot[3:], d.xpos[engine.foot_body[stance]],
                         engine.foot_body[stance])
        drift = jdot @ d.qvel
        kkt = np.block([[full, -jac.T], [jac, np.zeros((6, 6))]])
        sol = np.linalg.solve(kkt, np.r_[gen - d.qfrc_bias, -drift])
        vdot_mj = sol[:m.nv][engine.dof_idx]
        q12, v12 = d.qpos[engine.qpos_idx].copy(), d.qvel[engine.dof_idx].copy()
        vdot_pin, _ = pinocchio_stance_dynamics(reference, stance, q12, v12, tau, tau_ankle)
        assert np.abs(vdot_mj - vdot_pin).max() < 1e-6


def test_terrain_is_steps_with_risers_halfway() -> None:
    """Each foothold's patch reaches halfway to its neighbours."""
    boxes = terrain_boxes(FEET)
    assert boxes[0][1] == pytest.approx(0.15) and boxes[1][:2] == pytest.approx((0.15, 0.45))
    assert [b[2] for b in boxes] == [0.0, 0.1, 0.05]


def test_flat_walk_completes_under_mujoco(problems_dir: Path) -> None:
    """The enforced flat walk from small initial errors under MuJoCo: every step, footholds
    within 1 cm, hip RMS after the first landing ≤ 2 cm."""
    from phasewalk.sim.summary import summarize
    from phasewalk.sim.walk import run_walk

    pr = load_problem(problems_dir / "flat_terrain.toml")
    pr = pr.replace(physics=dataclasses.replace(pr.physics, engine=EngineKind.MUJOCO),
                    control=dataclasses.replace(pr.control,
                                                contact_model=ContactModel.ENFORCED),
                    initial_error=InitialError((0.02, 0.02, 0.02), (0.05, 0.05, 0.05)))
    walk = run_walk(pr)
    r = walk.result
    assert r.engine == "mujoco"
    assert r.outcome.completed and r.outcome.steps_taken == pr.n_steps - 1
    s = summarize(walk)
    assert max(landing.foothold_error for landing in s.landings) < 0.01
    assert s.rms_settled[0] <= 0.02
    # the measured ground moment is stored: it gives the loop's (measured) CoP margins, and
    # the real foot's CoP is not the commanded one
    fz = r.force[:, 2]
    on = fz > 1.0
    half = walk.biped.foot.length / 2
    np.testing.assert_allclose(r.margins[on, 2], half - np.abs(r.ground_moment[on, 1]) / fz[on],
                               atol=1e-9)
    assert 1e-4 < s.cop_gap[0] < 0.02
    assert "CoP measured vs commanded" in s.table()


def test_cli_sim_engine_mujoco(tmp_path: Path, problems_dir: Path,
                               capsys: pytest.CaptureFixture[str]) -> None:
    """`phasewalk sim --engine mujoco` runs the loop on MuJoCo, records it and says so; the
    summary reports the commanded wrench against the sole."""
    from phasewalk.cli import main

    from phasewalk.problem import dump_problem

    pr = load_problem(problems_dir / "flat_terrain.toml")
    pr = pr.replace(steps=pr.steps[:4], name="short",
                    control=dataclasses.replace(pr.control,
                                                contact_model=ContactModel.ENFORCED),
                    initial_error=InitialError((-0.02, -0.02, -0.02), (-0.05, -0.05, -0.05)))
    path = tmp_path / "short.toml"
    dump_problem(pr, path)
    out = tmp_path / "short.rrd"
    assert main(["sim", str(path), "--engine", "mujoco", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "engine mujoco" in text and "steps taken 3 / 3" in text
    assert "commanded CoP/ankle torques outside the sole" in text
    assert out.is_file() and out.stat().st_size > 0


@pytest.mark.parametrize("latency", [0.0, None])
def test_push_walk_replans_and_completes_under_mujoco(problems_dir: Path,
                                                      latency: float | None) -> None:
    """`push_recovery` (enforced, small errors, +0.2 m/s at x = 0.7 m) under MuJoCo re-plans
    once by keyframe, as under Pinocchio, and walks every step on the moved foothold (whose
    ground, and so the sole clearance of the regenerated swing, stays where it was): with
    the re-plan in effect at once and at the default 10 ms latency (the moved foot landed
    15.9 mm off there while the regenerated swing started at the detection)."""
    from phasewalk.sim.summary import summarize
    from phasewalk.sim.walk import run_walk

    pr = load_problem(problems_dir / "push_recovery.toml")
    pr = pr.replace(physics=dataclasses.replace(pr.physics, engine=EngineKind.MUJOCO))
    if latency is not None:
        pr = pr.replace(replanning=dataclasses.replace(pr.replanning, latency=latency))
    walk = run_walk(pr)
    assert len(walk.replans) == 1 and walk.result.outcome.completed
    s = summarize(walk)
    assert max(landing.foothold_error for landing in s.landings) < 0.01
    assert s.rms_settled[0] <= 0.02


def _contact_wrench(engine: MujocoEngine, stance: Stance) -> tuple[np.ndarray, np.ndarray]:
    """The ground's wrench on a sole about its ankle point, contact by contact
    (``mj_contactForce`` in each contact frame, rotated to the world)."""
    m, d = engine.model, engine.data
    g, ankle = engine.sole[stance], d.site_xpos[engine.site[stance]]
    force, moment, cf = np.zeros(3), np.zeros(3), np.zeros(6)
    for i in range(d.ncon):
        c = d.contact[i]
        if g not in (c.geom1, c.geom2) or c.efc_address < 0:
            continue
        mujoco.mj_contactForce(m, d, i, cf)
        f = c.frame.reshape(3, 3).T @ cf[:3] * (-1.0 if c.geom1 == g else 1.0)
        force += f
        moment += np.cross(c.pos - ankle, f)
    return force, moment


@pytest.mark.parametrize("elliptic", [True, False])
def test_ground_wrench_is_the_sum_of_the_contact_forces(problems_dir: Path,
                                                        elliptic: bool) -> None:
    """The engine's measured stance wrench (the foot's external wrench from
    ``mj_rnePostConstraint`` less its own ankle couple, after a constraint solve) equals the
    contact forces summed one by one, for both friction cones, in states where the sole is
    loaded and rocking."""
    from phasewalk.planner import plan
    from phasewalk.sim.reference import StepReference
    from phasewalk.sim.simulator import initial_state
    from phasewalk.trajectory import generate

    pr = load_problem(problems_dir / "flat_terrain.toml")
    biped = load_biped()
    pl = plan(pr)
    nominal = generate(pl, biped, pr.trajectory)
    q, v = initial_state(biped, pr, pl, StepReference(nominal, pl))
    first = pl.steps[0]
    feet = np.array([s.foot for s in pl.steps] + [pl.next_foot])
    eng = MujocoEngine(biped, feet, MjcfOptions(elliptic=elliptic))
    eng.reset(first.t_start, q, v, first.stance, np.asarray(first.foot))
    rng = np.random.default_rng(5)
    checked = 0
    for k in range(20):
        tau, tau_ankle = rng.uniform(-20, 20, 6), rng.uniform(-5, 5, 3)
        if k == 0:  # after the reset: the state's own solve
            force, moment = eng.ground_wrench(tau, tau_ankle)
        else:  # the state's forces under the inputs held, as each physics step solves them
            mujoco.mj_forward(eng.model, eng.data)
            force, moment = eng._solved_wrench()
        ref_f, ref_m = _contact_wrench(eng, first.stance)
        assert np.abs(force - ref_f).max() < 1e-9 * max(1.0, np.abs(ref_f).max())
        assert np.abs(moment - ref_m).max() < 1e-9 * max(1.0, np.abs(ref_m).max())
        checked += ref_f[2] > 50.0
        eng.advance(tau, tau_ankle, eng.t + 1e-3, 0.0)
    assert checked >= 10  # the sole carried the robot in most of them
