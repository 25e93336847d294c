r"""A step's nominal outputs as numbers: one prebuilt Function for every step of every trajectory.

:func:`step_outputs` evaluates p, ṗ, p̈ of Eq. 20 for one step k from its parameters θ_k
(:data:`STEP_REFERENCE`: the window, the CoM flow's start state, ω_k, foot and surface, δ, the
Bézier control points), so a new reference — a re-plan — is new numbers, never a new
Function. With it live the one-call checks the trajectory generator runs on every (re)generated
step: the IK of many output samples at once (reach, joint limits, singularity, as
``Biped.solve_inverse_kinematics`` checks one), the control points of a step's curves, and the
CoM flow at sample times.

Module cache: ``step_outputs``, ``step_samples(n)`` and ``curve_points`` are symbolic templates
(of nothing, or of the sample count n), immutable once built; the robot's Functions and their
buffered calls live on the Biped (``Biped.cached``).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from typing import cast

import casadi as ca
import numpy as np

from phasewalk.buffered import BufferedFunction
from phasewalk.model import Biped, BipedFrame
from phasewalk.model.ik import leg_geometry
from phasewalk.model.layout import leg_slice
from phasewalk.planner import StepPlan
from phasewalk.problem import Stance
from phasewalk.trajectory.bezier_polynomials import bezier_derivatives
from phasewalk.trajectory.curves import swing_control_points, trunk_control_points

__all__ = ["STEP_REFERENCE", "WINDOW_EDGE", "com_samples", "curve_points", "ik_check",
           "sampled_outputs", "step_curve_points", "step_outputs", "step_samples",
           "unreachable_samples"]

_LIMIT_TOL = 1e-9  # as model.ik.solve_inverse_kinematics
_SINGULAR = 1e-6

WINDOW_EDGE = 1e-9
"""How far inside ζ_k a step's window ends [s] (the outputs switch steps at ζ_k)."""

STEP_REFERENCE: tuple[tuple[str, int], ...] = (
    ("t_start", 1), ("t_end", 1), ("t_upright", 1), ("com_start", 4), ("omega", 1),
    ("foot", 3), ("surface", 3), ("com_offset", 3), ("swing_control", 21),
    ("trunk_control", 18))
"""Names and sizes of a step's reference parameters θ_k (:attr:`StepRecord.reference`):
ζ_{k−1}, ζ_k, t_p [s]; the CoM's (x, y, ẋ, ẏ) at ζ_{k−1} [m, m/s]; ω_k [1/s]; p_foot,k [m];
the surface (a, b, c); δ [m]; the swing and trunk Bézier control points (column-major)."""


@functools.cache
def step_outputs() -> ca.Function:
    r"""p, ṗ, p̈ of Eq. 20 for one step from its parameters θ_k (:data:`STEP_REFERENCE`).

    The hip is the torque-free PIPM flow of the step (Eq. 4) from its start state less δ,
    the trunk its Bézier curve until t_p and upright after, the swing ankle its Bézier curve;
    outside [ζ_{k−1}, ζ_k] the same closed forms continue. One Function for every step of
    every trajectory: a new reference is new numbers, never a new Function.

    Returns:
        Function ``step_outputs``: inputs ``t`` [s], ``theta``; outputs ``p``, ``dp``,
        ``ddp`` (9 each).
    """
    t = ca.SX.sym("t")
    theta = ca.SX.sym("theta", sum(n for _, n in STEP_REFERENCE))
    th, i = {}, 0
    for name, size in STEP_REFERENCE:
        th[name] = theta[i:i + size]
        i += size
    t0, t1, tp, w = th["t_start"], th["t_end"], th["t_upright"], th["omega"]
    tau = t - t0
    ch, sh = ca.cosh(w * tau), ca.sinh(w * tau)
    pos, vel, acc = [], [], []
    for j in (0, 1):
        d0, v0 = th["com_start"][j] - th["foot"][j], th["com_start"][2 + j]
        d = d0 * ch + v0 / w * sh
        pos.append(th["foot"][j] + d)
        vel.append(d0 * w * sh + v0 * ch)
        acc.append(w**2 * d)
    a, b, c = th["surface"][0], th["surface"][1], th["surface"][2]
    hip = [ca.vertcat(pos[0], pos[1], a * pos[0] + b * pos[1] + c) - th["com_offset"],
           ca.vertcat(vel[0], vel[1], a * vel[0] + b * vel[1]),
           ca.vertcat(acc[0], acc[1], a * acc[0] + b * acc[1])]
    dur = t1 - t0
    sw = bezier_derivatives(ca.reshape(th["swing_control"], 3, 7), tau / dur, dur)
    tr = bezier_derivatives(ca.reshape(th["trunk_control"], 3, 6), tau / (tp - t0), tp - t0)
    upright = t < tp
    tr = [ca.if_else(upright, x, ca.DM.zeros(3)) for x in tr]
    out = [ca.vertcat(hip[j], tr[j], sw[j]) for j in range(3)]
    return ca.Function("step_outputs", [t, theta], out, ["t", "theta"], ["p", "dp", "ddp"])


@functools.cache
def step_samples(n: int) -> ca.Function:
    """``step_outputs`` at n times of one step: (t (1×n), θ) → p, dp, ddp (9×n)."""
    return step_outputs().map(f"step_samples_{n}", "serial", n, [1], [])


@functools.cache
def curve_points() -> ca.Function:
    """The swing and trunk control points of a step as one Function (one call per step)."""
    a = [ca.SX.sym(n, 3) for n in ("lift", "lift_v", "landing", "v_td", "heights")]
    dur, t0, tv, tp = ca.SX.sym("T"), ca.SX.sym("trunk0", 3), ca.SX.sym("trunk_v", 3), \
        ca.SX.sym("Tp")
    advance = ca.SX.sym("advance", 3)
    return ca.Function("curve_points", [*a, dur, t0, tv, tp, advance],
                       [swing_control_points(*a, dur, advance),
                        trunk_control_points(t0, tv, tp)])


def ik_check(biped: Biped, stance: Stance, n: int) -> ca.Function:
    """IK of n output samples of one stance in one call: (P, Ṗ (9×n), stance ankle) → rows
    q (12), v (12), then per leg (stance, swing) the IK's reach (|d|, ρ, cos κ) and the 3×3
    leg Jacobian of the ankle (column-major); built once per robot and n (kept on it)."""
    def build() -> ca.Function:
        p, dp, st = ca.SX.sym("p", 9), ca.SX.sym("dp", 9), ca.SX.sym("stance_ankle", 3)
        q, v = biped.inverse_kinematics(stance)(p, dp, st)
        rows = [q, v]
        for side, ankle in ((stance, st), (stance.other, p[6:9])):
            _, reach = biped.leg_inverse_kinematics(side)(p[0:3], p[3:6], ankle)
            jac = biped.frame_kinematics(BipedFrame.ankle(side))(q, v)[2][:3, leg_slice(side)]
            rows += [reach, ca.reshape(jac, 9, 1)]
        one = ca.Function(f"ik_check_{stance.value}", [p, dp, st], [ca.vertcat(*rows)])
        return one if n == 1 else one.map(f"ik_check_{stance.value}_{n}", "serial", n, [2], [])

    return cast(ca.Function, biped.cached(f"ik_check_{stance.value}_{n}", build))


def _buffered(biped: Biped, key: str, build: Callable[[], ca.Function]) -> BufferedFunction:
    """The buffered call of a Function, kept on the robot (its hot paths call it per step)."""
    def make() -> ca.Function:
        return cast(ca.Function, BufferedFunction(build()))

    return cast(BufferedFunction, biped.cached(f"{key}_buffered", make))


def sampled_outputs(biped: Biped, ts: np.ndarray, theta: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`step_samples` at the times ``ts`` [s] of one step θ_k: p, ṗ, p̈ (9×n each),
    through the robot's buffered call."""
    n = len(ts)
    out = _buffered(biped, f"step_samples_{n}", lambda: step_samples(n))(ts, theta)
    return tuple(o.reshape((9, n), order="F") for o in out)  # type: ignore[return-value]


def step_curve_points(biped: Biped, *args: object) -> tuple[np.ndarray, np.ndarray]:
    """:func:`curve_points` (same arguments) through the robot's buffered call: the swing
    (3×7) and trunk (3×6) control points."""
    swing, trunk = _buffered(biped, "curve_points", curve_points)(*args)
    return swing.reshape((3, 7), order="F"), trunk.reshape((3, 6), order="F")


def _smallest_singular_value(jac: np.ndarray) -> np.ndarray:
    """σ_min of 3×3 matrices given column-major as the 9 rows of ``jac`` (9×n). Where
    |det J| / ‖J‖_F² (a lower bound of σ_min) already clears ``_SINGULAR`` that bound is
    returned; the SVD is computed only for the others."""
    a, b, c, d, e, f, g, h, i = jac
    det = a * (e * i - h * f) - d * (b * i - h * c) + g * (b * f - e * c)
    bound = np.abs(det) / np.maximum(np.sum(jac**2, axis=0), 1e-300)
    low = bound < _SINGULAR
    if low.any():
        mats = jac[:, low].T.reshape(-1, 3, 3)
        bound[low] = np.linalg.svd(mats, compute_uv=False)[:, -1]
    return bound


def unreachable_samples(biped: Biped, stance: Stance, p: np.ndarray, dp: np.ndarray,
                 ankle: np.ndarray) -> list[int]:
    """Columns of (P, Ṗ) that fail a check of ``Biped.solve_inverse_kinematics`` (reach,
    hip roll defined, joint limits, not singular), all samples in one evaluation."""
    n = p.shape[1]
    (out,) = _buffered(biped, f"ik_check_{stance.value}_{n}",
                       lambda: ik_check(biped, stance, n))(p, dp, ankle)
    out = out.reshape((48, n), order="F")
    q = out[0:12]
    ok = np.all(np.isfinite(out), axis=0)
    ok &= np.all((q[6:] >= biped.joint_lower[:, None] - _LIMIT_TOL)
                 & (q[6:] <= biped.joint_upper[:, None] + _LIMIT_TOL), axis=0)
    for side, row in ((stance, 24), (stance.other, 36)):
        g = leg_geometry(biped, side)
        ok &= (out[row] <= g.thigh + g.shank + 1e-12) & (out[row + 1] >= 1e-9)
        jac = np.where(np.isfinite(out[row + 3:row + 12]), out[row + 3:row + 12], 0.0)
        ok &= _smallest_singular_value(jac) >= _SINGULAR
    return [int(i) for i in np.flatnonzero(~ok)]


def com_samples(step: StepPlan, ts: Sequence[float]) -> np.ndarray:
    """p_CoM at times of one step: its torque-free PIPM flow (Eq. 4) in numpy [m] (n×3)."""
    x = step.start_state
    w, tau = step.omega, np.asarray(ts, float) - step.t_start
    ch, sh = np.cosh(w * tau), np.sinh(w * tau)
    f = step.pivot
    xy = [f[j] + (x[j] - f[j]) * ch + x[3 + j] / w * sh for j in (0, 1)]
    a, b, c = step.surface
    return np.stack([xy[0], xy[1], a * xy[0] + b * xy[1] + c], axis=1)
