"""The torque QP of Section 5.2 against the closed-form law and an independent solve."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.optimize

from model_fixtures import biped, walking_outputs  # noqa: F401 - fixture
from phasewalk.control import ContactGroup, PinocchioTerms, TorqueQP, closed_form_law
from phasewalk.control.linearization import TAU, TAU_ANKLE, VDOT
from phasewalk.exceptions import ControlError, PhasewalkError
from phasewalk.model import Biped
from phasewalk.problem import ContactModel, Control, Stance

STANCES = [Stance.LEFT, Stance.RIGHT]
KP, KD = 400.0, 40.0


def _cases(biped: Biped, stance: Stance, n: int, seed: int
           ) -> list[tuple[np.ndarray, ...]]:
    """(q, v, p, dp, ddp): IK states near plausible outputs, references a little away."""
    rng = np.random.default_rng(seed)
    side = 0.1 if stance is Stance.LEFT else -0.1
    out = []
    for p, dp, ankle in walking_outputs(n, seed=seed, stance_y=side):
        q, v = biped.solve_inverse_kinematics(stance, p, dp, ankle)
        out.append((q, v, p + rng.uniform(-0.03, 0.03, 9), dp + rng.uniform(-0.2, 0.2, 9),
                    rng.uniform(-2.0, 2.0, 9)))
    return out


def _input_map(biped: Biped, stance: Stance, q: np.ndarray, v: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(D, d, e_target ingredients) by eliminating the equalities numerically: r̈ = D u + d."""
    t = PinocchioTerms(biped)(stance, q, v)
    kkt = np.block([[t.M, -t.J_p.T], [t.J_p, np.zeros((3, 3))]])
    b = np.zeros((12, 9))
    b[6:12, :6] = np.eye(6)
    b[:, 6:] = t.J_omega.T
    sol = np.linalg.solve(kkt, np.block([[b, -t.h[:, None]],
                                         [np.zeros((3, 9)), -t.jdot_p_v[:, None]]]))
    acc = t.J_r @ sol[:12]
    return acc[:, :9], acc[:, 9] + t.jdot_r_v, t.r


@pytest.mark.parametrize("stance", STANCES)
def test_qp_equals_closed_form_law(biped: Biped, stance: Stance) -> None:
    """With no inequality active and λ = 0 the QP solution is the closed form law (1e-8)."""
    qp = TorqueQP(biped, Control(kp=KP, kd=KD, regularization=0.0), stance,
                  torque_limit=np.full(6, 1e6))
    terms = PinocchioTerms(biped)
    for q, v, p, dp, ddp in _cases(biped, stance, 10, seed=3):
        sol = qp.solve(q, v, p, dp, ddp)
        ref = closed_form_law(terms(stance, q, v), v, p, dp, ddp, KP, KD)
        assert not sol.active.any()
        assert np.abs(sol.x - ref).max() < 1e-8
        assert sol.residual < 1e-8


@pytest.mark.parametrize("stance", STANCES)
def test_torque_limit_holds_with_least_residual(biped: Biped, stance: Stance) -> None:
    """Active torque limits hold and the tracking residual equals scipy's lsq_linear (1e-6)."""
    for q, v, p, dp, ddp in _cases(biped, stance, 4, seed=5):
        free = closed_form_law(PinocchioTerms(biped)(stance, q, v), v, p, dp, ddp, KP, KD)
        limit = 0.5 * np.abs(free[TAU]) + 0.1
        qp = TorqueQP(biped, Control(kp=KP, kd=KD, regularization=0.0), stance,
                      torque_limit=limit)
        sol = qp.solve(q, v, p, dp, ddp)
        assert sol.active[0]
        assert np.all(np.abs(sol.tau) <= limit + 1e-7)
        d_mat, d_vec, r = _input_map(biped, stance, q, v)
        t = PinocchioTerms(biped)(stance, q, v)
        target = ddp - KP * (r - p) - KD * (t.J_r @ v - dp)
        lo = np.concatenate([-limit, np.full(3, -np.inf)])
        ref = scipy.optimize.lsq_linear(d_mat, target - d_vec, bounds=(lo, -lo),
                                        tol=1e-13, lsmr_tol="auto", max_iter=2000)
        best = np.linalg.norm(d_mat @ ref.x + d_vec - target)
        achieved = np.linalg.norm(t.J_r @ sol.vdot + t.jdot_r_v - target)
        assert abs(achieved - best) < 1e-6 * max(1.0, best)
        assert abs(sol.residual - achieved) < 1e-6 * max(1.0, best)
        assert np.abs(np.concatenate([sol.tau, sol.tau_ankle]) - ref.x).max() < 1e-4


def test_enforced_contact_rows_hold(biped: Biped) -> None:
    """Under ``enforced`` the solution keeps the foot's wrench inside its rows (1e-7)."""
    qp = TorqueQP(biped, Control(contact_model=ContactModel.ENFORCED), Stance.LEFT)
    for q, v, p, dp, ddp in _cases(biped, Stance.LEFT, 6, seed=7):
        sol = qp.solve(q, v, p, dp, ddp)
        out = qp.evaluate(q, v, p, dp, ddp)
        rows = out["C"] @ sol.x
        assert np.all(rows >= out["l"] - 1e-7) and np.all(rows <= out["u"] + 1e-7)
        assert qp.row_groups.count(ContactGroup.COP_X) == 2


def test_failed_qp_raises_control_error(biped: Biped) -> None:
    """An unsolved QP (iteration limit 1 with active limits) raises ControlError with status."""
    q, v, p, dp, ddp = _cases(biped, Stance.LEFT, 1, seed=9)[0]
    qp = TorqueQP(biped, Control(contact_model=ContactModel.ENFORCED), Stance.LEFT,
                  torque_limit=np.full(6, 0.1), max_iter=1)
    with pytest.raises(ControlError, match="PROXQP_MAX_ITER_REACHED") as info:
        qp.solve(q, v, p, dp, ddp)
    assert isinstance(info.value, PhasewalkError) and info.value.solver == "proxqp"


def test_qp_reports_output_errors(biped: Biped) -> None:
    """The QP data's y and ẏ are r(q) − p and J_r v − ṗ from Pinocchio (1e-10)."""
    qp = TorqueQP(biped, Control(), Stance.RIGHT)
    q, v, p, dp, ddp = _cases(biped, Stance.RIGHT, 1, seed=11)[0]
    sol = qp.solve(q, v, p, dp, ddp)
    t = PinocchioTerms(biped)(Stance.RIGHT, q, v)
    assert np.abs(sol.y - (t.r - p)).max() < 1e-10
    assert np.abs(sol.dy - (t.J_r @ v - dp)).max() < 1e-10
    assert sol.x[VDOT].shape == (12,) and sol.x[TAU_ANKLE].shape == (3,)


def test_enforced_qp_solves_whenever_feasible(biped: Biped) -> None:
    """On random states, the enforced QP solves wherever a HiGHS LP finds its constraints feasible."""
    from scipy.optimize import linprog

    qp = TorqueQP(biped, Control(contact_model=ContactModel.ENFORCED), Stance.LEFT)
    feasible = 0
    for q, v, p, dp, ddp in _cases(biped, Stance.LEFT, 12, seed=7):
        out = qp.evaluate(q, v, p, dp, ddp)
        a_eq, b_eq = out["At"].T.copy(), out["b"].copy()
        c, lo, up = out["C"].copy(), out["l"].copy(), out["u"].copy()
        fu, fl = np.isfinite(up), np.isfinite(lo)
        lp = linprog(np.zeros(a_eq.shape[1]), A_ub=np.vstack([c[fu], -c[fl]]),
                     b_ub=np.r_[up[fu], -lo[fl]], A_eq=a_eq, b_eq=b_eq,
                     bounds=[(None, None)] * a_eq.shape[1], method="highs")
        if lp.status != 0:
            continue
        feasible += 1
        sol = qp.solve(q, v, p, dp, ddp)
        assert np.all(out["C"] @ sol.x <= out["u"] + 1e-7)
    assert feasible >= 8
