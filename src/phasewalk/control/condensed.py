r"""The torque QP of :mod:`phasewalk.control.qp` condensed onto its 9 free directions.

The 15 equalities of the torque QP (12 stance-constrained dynamics rows, 3 ankle rows) leave
exactly 9 free directions, and the output accelerations a = J_r v̇ [m/s², rad/s²] (9) are
coordinates of them: the stance foot is fully actuated, so

    [J_p; J_r] v̇ = [−J̇_p v; a]                       (K = [J_p; J_r] is 12×12, invertible),
    B u = M v̇ + h,   u = (τ, τ_ankle, f),   B = [Sᵀ, J_ωᵀ, J_pᵀ]   (12×12, invertible),

give every decision variable as an affine function x = x₀ + N a of a (N 24×9). Substituting
into the QP (same cost, same inequalities) gives the condensed QP in a alone,

    min_a  ½‖a − t‖² + ½ λ ‖W a + w₀‖²       (t = r̈_des − J̇_r v, W = rows τ, τ_ankle of N)
    s.t.   l − C x₀ ≤ C N a ≤ u − C x₀,

which is the same optimization problem in other coordinates: same minimizer x, same
inequality multipliers. B is block triangular (Sᵀ is the identity on the six joint rows), so
(τ_ankle, f) come from its 6×6 floating-base block and τ from the joint rows.

Under the ``enforced`` model the contact rows scale with the load-transfer support s ∈ (0, 1]
(the sole's half sizes times s, :meth:`phasewalk.control.qp.TorqueQP.set_support`); the rows are
affine in s, so s is an input here, not a rebuilt matrix.
"""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np

from phasewalk.control.contact_limits import ContactLimits, contact_rows, contact_upper
from phasewalk.control.linearization import FORCE, N_VARS, TAU, TAU_ANKLE, VDOT
from phasewalk.control.tracking import tracking_terms
from phasewalk.model.biped import Biped
from phasewalk.model.layout import ACTUATED
from phasewalk.problem import Stance

__all__ = ["N_FREE", "CONDENSED_INPUTS", "build_condensed_data", "contact_rows_affine"]

N_FREE = 9
"""Free directions of the torque QP: the output accelerations a = J_r v̇ (9)."""

CONDENSED_INPUTS = ("q", "v", "p", "dp", "ddp", "kp", "kd", "reg", "support")
"""Inputs of :func:`build_condensed_data` and of the tick (units in its docstring)."""


def contact_rows_affine(contact: ContactLimits) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                          np.ndarray]:
    """The contact rows of a sole scaled by s about the ankle, as C_c(s) = C₀ + s C₁.

    Every row of :func:`~phasewalk.control.contact_limits.contact_rows` is affine in the
    half sizes (L/2, W/2), and so in s when both scale by s.

    Returns:
        C₀ (17×6), C₁ (17×6), lower bounds (17), upper bounds (17) on (τ_ankle, f).
    """
    c_full, lower, groups = contact_rows(contact)
    c_zero = contact_rows(dataclasses.replace(contact, half_length=0.0, half_width=0.0))[0]
    return c_zero, c_full - c_zero, lower, contact_upper(groups)


PRUNE_SAMPLES = 8
"""Random states at which :func:`_pruned` evaluates a Jacobian's entries."""


def _pruned(biped: Biped, q: ca.SX, expr: ca.SX) -> ca.SX:
    """``expr`` (a function of q) with its entries that are constant 0 or 1 replaced by the
    constant: the Jacobians of the floating base carry identities and many zeros that the
    symbolic kinematics does not see (e.g. ∂p_H/∂q = [I 0]). An entry counts as constant
    when it equals it to 1e-14 at ``PRUNE_SAMPLES`` random configurations (base within ±1 m
    and ±1 rad, joints within their limits); an analytic function that is not constant is
    nonzero there with probability 1. The solves below then skip those entries.
    """
    f = ca.Function("pruned", [q], [ca.densify(expr)])
    rng = np.random.default_rng(0)
    zero = np.ones(expr.shape, bool)
    one = np.ones(expr.shape, bool)
    for _ in range(PRUNE_SAMPLES):
        qs = np.concatenate([rng.uniform(-1.0, 1.0, 6),
                             rng.uniform(biped.joint_lower, biped.joint_upper)])
        val = np.array(f(qs))
        zero &= np.abs(val) < 1e-14
        one &= np.abs(val - 1.0) < 1e-14
    out = ca.SX(expr)
    for i, j in zip(*np.nonzero(zero | one), strict=True):
        out[int(i), int(j)] = 1.0 if one[i, j] else 0.0
    return ca.sparsify(out)


def _sparse_solve(a_mat: ca.SX, b_mat: ca.SX) -> ca.SX:
    """A⁻¹ B for a square SX A, using its structure: rows with a single unknown left are
    solved by division (the identity rows of the floating base), the rest splits into the
    connected blocks of its sparsity (each leg), each solved densely (``casadi.solve``)."""
    n = a_mat.size1()
    pattern = np.array(ca.DM(a_mat.sparsity(), 1)) != 0
    x: list[ca.SX | None] = [None] * n
    rows_left = set(range(n))
    rhs = [b_mat[i, :] for i in range(n)]
    progress = True
    while progress:  # singleton rows
        progress = False
        for i in sorted(rows_left):
            unknown = [j for j in np.flatnonzero(pattern[i]) if x[j] is None]
            if len(unknown) == 1:
                j = int(unknown[0])
                known = sum((a_mat[i, k] * x[k] for k in np.flatnonzero(pattern[i])
                             if x[k] is not None), ca.SX.zeros(1, b_mat.size2()))
                x[j] = (rhs[i] - known) / a_mat[i, j]
                rows_left.discard(i)
                progress = True
    cols_left = [j for j in range(n) if x[j] is None]
    while cols_left:  # connected blocks of the rest
        block_c, block_r = {cols_left[0]}, set()
        grown = True
        while grown:
            grown = False
            for i in rows_left - block_r:
                if any(pattern[i, j] for j in block_c):
                    block_r.add(i)
                    new = {int(j) for j in np.flatnonzero(pattern[i]) if x[j] is None}
                    grown = grown or not new <= block_c
                    block_c |= new
        rs, cs = sorted(block_r), sorted(block_c)
        sub_b = ca.vertcat(*[rhs[i] - sum((a_mat[i, k] * x[k] for k in np.flatnonzero(pattern[i])
                                           if x[k] is not None),
                                          ca.SX.zeros(1, b_mat.size2())) for i in rs])
        sol = ca.solve(a_mat[rs, cs], sub_b)
        for t, j in enumerate(cs):
            x[j] = sol[t, :]
        rows_left -= block_r
        cols_left = [j for j in range(n) if x[j] is None]
    return ca.vertcat(*x)


def build_condensed_data(biped: Biped, stance: Stance, torque_limit: np.ndarray,
                         contact: ContactLimits | None) -> ca.Function:
    """``cqp_data_<stance>(q, v, p, dp, ddp, kp, kd, reg, support) -> (H, g, C, l, u, x0, N,
    y, dy, target)``, every output dense.

    Inputs: q [m, rad] (12), v [m/s, rad/s] (12), the nominal outputs p, ṗ, p̈ (9 each),
    K_P [1/s²] and K_D [1/s] diagonals (9 each), λ [-] (1), the support scale s [-] (1, no
    effect without contact rows). Outputs: the condensed QP ``min ½ aᵀHa + gᵀa, l ≤ C a ≤ u``
    (H 9×9, C (6 or 23)×9, infinite bounds where a row is one-sided), the map x = x0 + N a to
    the 24 variables (v̇, τ, τ_ankle, f), the output errors y = r − p, ẏ = J_r v − ṗ, and
    ``target`` t = r̈_des − J̇_r v.

    Args:
        biped: The robot.
        stance: The stance foot.
        torque_limit: τ_max of the six hip/knee joints [N·m] (6).
        contact: Foot limits to enforce as rows (at s = 1), or None (``assumed``).
    """
    t = tracking_terms(biped, stance)
    q, reg, m, h, jdp, target = t.q, t.reg, t.m, t.h, t.jdp, t.target
    support = ca.SX.sym("support")

    # v̇ = v0 + V a from K v̇ = (−J̇_p v, a).
    jp, jr, jw = (_pruned(biped, q, e) for e in (t.jp, t.jr, t.jw))
    k_mat = ca.vertcat(jp, jr)
    rhs = ca.horzcat(ca.vertcat(-jdp, ca.SX.zeros(9)),
                     ca.vertcat(ca.SX.zeros(3, 9), ca.SX.eye(9)))
    vsol = _sparse_solve(k_mat, rhs)
    vdot0, vdot_a = vsol[:, 0], vsol[:, 1:]
    # B u = M v̇ + h: base rows give (τ_ankle, f), joint rows then τ.
    gen0, gen_a = m @ vdot0 + h, m @ vdot_a
    base = slice(0, 6)
    b_base = ca.horzcat(jw[:, base].T, jp[:, base].T)
    wsol = _sparse_solve(b_base, ca.horzcat(gen0[base, :], gen_a[base, :]))
    jw_act, jp_act = jw[:, ACTUATED].T, jp[:, ACTUATED].T
    tau_all = ca.horzcat(gen0[ACTUATED, :], gen_a[ACTUATED, :]) \
        - jw_act @ wsol[:3, :] - jp_act @ wsol[3:, :]
    x0 = ca.SX.zeros(N_VARS)
    n_mat = ca.SX.zeros(N_VARS, N_FREE)
    x0[VDOT], n_mat[VDOT, :] = vdot0, vdot_a
    x0[TAU], n_mat[TAU, :] = tau_all[:, 0], tau_all[:, 1:]
    x0[TAU_ANKLE], n_mat[TAU_ANKLE, :] = wsol[:3, 0], wsol[:3, 1:]
    x0[FORCE], n_mat[FORCE, :] = wsol[3:, 0], wsol[3:, 1:]

    w_mat = ca.vertcat(n_mat[TAU, :], n_mat[TAU_ANKLE, :])
    w0 = ca.vertcat(x0[TAU], x0[TAU_ANKLE])
    hess = ca.SX.eye(N_FREE) + reg * (w_mat.T @ w_mat)
    grad = -target + reg * (w_mat.T @ w0)

    limit = np.asarray(torque_limit, float)
    c_rows = [n_mat[TAU, :]]
    lower = [-limit - x0[TAU]]
    upper = [limit - x0[TAU]]
    if contact is not None:
        c0, c1, lo, up = contact_rows_affine(contact)
        c_c = ca.DM(c0) + support * ca.DM(c1)
        z0, z_a = x0[18:24], n_mat[18:24, :]
        shift = c_c @ z0
        c_rows.append(c_c @ z_a)
        lower.append(ca.DM(lo) - shift)
        upper.append(ca.DM(up) - shift)
    c_mat = ca.vertcat(*c_rows)
    return ca.Function(
        f"cqp_data_{stance.value}", [t.q, t.v, t.p, t.dp, t.ddp, t.kp, t.kd, reg, support],
        [ca.densify(e) for e in (hess, grad, c_mat, ca.vertcat(*lower), ca.vertcat(*upper),
                                 x0, n_mat, t.y, t.dy, target)],
        list(CONDENSED_INPUTS),
        ["H", "g", "C", "l", "u", "x0", "N", "y", "dy", "target"], {"cse": True})
