r"""Keyframe optimization: CoM heights, surfaces and apex velocities the legs can walk.

Algorithm 1 takes its keyframes on faith. Over uneven ground a constant CoM height above each
foothold puts switch poses out of the legs' reach, and where the constructed CoM path bends at
a switch the planned ż jumps by (a_k+1 − a_k) ẋ_s,k, which the impact cannot produce, so
condition (A2) of Section 6 fails by about that jump. This module chooses, per keyframe, the
CoM surface (hence the apex height z_apex,k and ω_k, Eq. 5) and the apex velocity (hence,
through Φ, the switch positions) closest to the user's keyframes such that

* every switch pose, the start pose and the mid-step poses are within both legs' reach with
  ``Planner.reach_margin`` (the knee limits less the knee margin give the reach band; along a
  step the stance leg's squared length is convex in x on the plane, so the end poses bound it),
* |Δż_k| ≤ ``Planner.zdot_jump_max`` at every switch, an exact (L1) penalty plus a quadratic
  one on the excess: met where the reach allows; where it does not, the excess is spread over
  the switches rather than left in one large jump,
* apex heights, apex velocities and switch fractions stay within the ``Planner`` bounds; the
  first keyframe's apex height may not rise above the user's (the walk starts from it) and may
  come down by ``FIRST_HEIGHT_DROP``.

The robot enters only as numbers (:class:`LegReach`), so this planner-layer module does not
import the model; :mod:`phasewalk.trajectory.reach` reads them from a Biped.

The NLP is simultaneous: variables are the first and last apex heights, the CoM heights at the
N switch vertices (the CoM path is piecewise linear with vertices at the switches, as
Algorithm 1 constructs it), the apex velocities, ω_k and the switch positions x_s,k, with
Eq. 5 and Φ's curve intersection as equality constraints. Its result is a set of explicit
surfaces (a_k, 0, c_k) and apex velocities that :func:`phasewalk.planner.keyframes.plan`
turns into the plan (the surfaces meet at the switches to the NLP's tolerance).

Module cache (``_solver``): the NLP per keyframe count M is a pure function of M and carries no
state between calls (start, parameters and bounds are passed each call; its stats are read
straight after it).
"""

from __future__ import annotations

import dataclasses
import functools
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from phasewalk.exceptions import UnreachableError
from phasewalk.planner.keyframes import Keyframes, Plan, plan_keyframes
from phasewalk.planner.state_space_planner import algorithm1
from phasewalk.problem import Planner, Stance

__all__ = ["FIRST_HEIGHT_DROP", "HEIGHT_SCALE", "JUMP_PENALTY", "JUMP_SPREAD", "SPEED_SCALE",
           "KeyframeChange", "KeyframeResult", "LegReach", "optimize_keyframes"]

HEIGHT_SCALE = 0.02
"""[m] An apex-height change of this size costs as much as ``SPEED_SCALE`` of apex velocity."""
SPEED_SCALE = 0.02
"""[m/s] See ``HEIGHT_SCALE``."""
JUMP_PENALTY = 1e3
"""[1/(m/s)] Weight of the ż jump in excess of ``zdot_jump_max`` (exact L1 penalty)."""
JUMP_SPREAD = 1e4
"""[1/(m/s)²] Weight of the squared excess: where the reach forbids meeting the limit, it
spreads the remaining slope change over several switches instead of one large jump (which the
L1 term alone would prefer, and which the impact meets worst)."""

FIRST_HEIGHT_DROP = 0.06
"""[m] How far the first keyframe's apex height may come down (it may not go up)."""

_SIDE = {Stance.LEFT: 1.0, Stance.RIGHT: -1.0}


@dataclass(frozen=True, slots=True)
class LegReach:
    """The robot's legs as the keyframe optimization sees them (plain numbers).

    Attributes:
        hip_offset_left: Left hip joint relative to the hip (trunk upright) [m] (3).
        hip_offset_right: Right hip joint relative to the hip [m] (3).
        thigh: Hip-to-knee length L₁ [m].
        shank: Knee-to-ankle length L₂ [m].
        knee_min: Knee lower limit (straight) plus the knee margin [rad].
        knee_max: Knee upper limit (fully bent) less the knee margin [rad].
        com_offset: δ, the whole-body CoM relative to the hip (hip = CoM − δ) [m] (3).
        clearance: Swing-ankle clearance over the terrain [m].
    """

    hip_offset_left: tuple[float, float, float]
    hip_offset_right: tuple[float, float, float]
    thigh: float
    shank: float
    knee_min: float
    knee_max: float
    com_offset: tuple[float, float, float]
    clearance: float

    def distance(self, knee: float) -> float:
        """Hip-joint-to-ankle distance at a knee angle [m]."""
        return float(np.sqrt(self.thigh**2 + self.shank**2
                             + 2 * self.thigh * self.shank * np.cos(knee)))

    @property
    def reach_max(self) -> float:
        """Longest hip-joint-to-ankle distance (knee at ``knee_min``) [m]."""
        return self.distance(self.knee_min)

    @property
    def reach_min(self) -> float:
        """Shortest hip-joint-to-ankle distance (knee at ``knee_max``) [m]."""
        return self.distance(self.knee_max)

    def hip_offset(self, side: float) -> tuple[float, float, float]:
        """The hip joint offset of the left (+1) or right (−1) leg."""
        return self.hip_offset_left if side > 0 else self.hip_offset_right


@dataclass(frozen=True, slots=True)
class KeyframeChange:
    """What the optimization changed at one keyframe (k is the step it belongs to).

    Attributes:
        index: Keyframe/step index k (the last is the landing target).
        com_height: (before, after) apex CoM height above the foothold z_apex,k [m].
        apex_velocity: (before, after) ẋ_apex,k [m/s].
        x_switch: (before, after) switch position ending step k [m] (None for the landing
            target).
    """

    index: int
    com_height: tuple[float, float]
    apex_velocity: tuple[float, float]
    x_switch: tuple[float, float] | None


@dataclass(frozen=True, slots=True)
class KeyframeResult:
    """The optimized keyframes and what changed.

    Attributes:
        keyframes: Keyframes to plan from (explicit surfaces when changed).
        changed: Whether anything was changed (False: the verbatim keyframes were fine).
        reasons: Why: each violation of the verbatim keyframes, naming the step.
        changes: Per keyframe, before and after.
        jumps_before: |Δż| per switch of the verbatim plan [m/s].
        jumps_after: |Δż| per switch of the result [m/s].
        status: Solver status ("verbatim" when nothing was solved).
        solve_time: Wall time of the optimization [s] (the check of the verbatim plan and the
            solves; not the one-time construction of the NLP).
    """

    keyframes: Keyframes
    changed: bool
    reasons: tuple[str, ...]
    changes: tuple[KeyframeChange, ...]
    jumps_before: tuple[float, ...]
    jumps_after: tuple[float, ...]
    status: str
    solve_time: float


def _jumps(p: Plan) -> list[float]:
    surf = [s.surface for s in p.steps] + [p.next_surface]
    return [abs((surf[k + 1][0] - s.surface[0]) * s.switch_state[3]
                + (surf[k + 1][1] - s.surface[1]) * s.switch_state[4])
            for k, s in enumerate(p.steps)]


def _labels(m: int) -> list[tuple[int, str]]:
    """(step, which leg and pose) of each reach row of the NLP."""
    n = m - 1
    out = []
    for k in range(n):
        out += [(k + 1, f"the trailing leg at the switch ζ_{k + 1}"),
                (k + 1, f"the leading leg at the switch ζ_{k + 1}")]
    out += [(1, "the stance leg at the start"), (1, "the swing leg at the start")]
    for k in range(n):
        out += [(k + 1, f"the stance leg at mid-step {k + 1}"),
                (k + 1, f"the swing leg at mid-step {k + 1}")]
    return out


def _violations(pl: Planner, reach: LegReach, m: int, quantities: dict[str, np.ndarray]
                ) -> list[str]:
    """Each condition the plan quantities violate, naming the step."""
    lo, hi = reach.reach_min + pl.reach_margin, reach.reach_max - pl.reach_margin
    out = []
    for (step, label), d2 in zip(_labels(m), quantities["reach"], strict=True):
        d = float(np.sqrt(max(d2, 0.0)))
        if not lo - 1e-9 <= d <= hi + 1e-9:
            out.append(f"step {step}: {label} would span {d:.3f} m, outside [{lo:.3f}, "
                       f"{hi:.3f}] m (the legs' reach {reach.reach_min:.3f}–"
                       f"{reach.reach_max:.3f} m less a {pl.reach_margin:g} m margin)")
    for k, j in enumerate(quantities["jumps"]):
        if abs(j) > pl.zdot_jump_max + 1e-9:
            out.append(f"step {k + 1}: ż jumps by {abs(j):.3f} m/s at the switch ζ_{k + 1} "
                       f"(more than zdot_jump_max = {pl.zdot_jump_max:g} m/s, which the impact "
                       "can meet)")
    for k, hr in enumerate(quantities["headroom"]):
        if hr < pl.swing_headroom - 1e-9:
            out.append(f"step {k + 1}: at mid-step the swing hip joint would be {hr:.3f} m above "
                       f"the height the swing ankle must clear (< swing_headroom = "
                       f"{pl.swing_headroom:g} m)")
    for k, f in enumerate(quantities["fraction"]):
        if not pl.switch_fraction_min - 1e-9 <= f <= pl.switch_fraction_max + 1e-9:
            out.append(f"step {k + 1}: the switch lies at {f:.2f} of the step, outside "
                       f"[{pl.switch_fraction_min:g}, {pl.switch_fraction_max:g}]")
    for k, z in enumerate(quantities["z_apex"]):
        if not pl.com_height_min - 1e-9 <= z <= pl.com_height_max + 1e-9:
            out.append(f"step {k + 1}: apex CoM height {z:.3f} m outside "
                       f"[{pl.com_height_min:g}, {pl.com_height_max:g}] m")
    return out


@functools.cache
def _solver(m: int) -> tuple[ca.Function, ca.Function, int]:
    """The NLP for M keyframes: solver, a Function of (x, p) giving the plan quantities, and
    the number of constraints."""
    n = m - 1
    x = ca.SX.sym("x", 2 + n + m + m + n + n)
    h0, hn = x[0], x[1]
    zv = x[2:2 + n]
    v = x[2 + n:2 + n + m]
    w = x[2 + n + m:2 + n + 2 * m]
    xs = x[2 + n + 2 * m:2 + 2 * n + 2 * m]
    slack = x[2 + 2 * n + 2 * m:]
    names = ("foot_x", "foot_y", "terrain", "com_height", "apex_velocity", "side")
    p = ca.SX.sym("p", 6 * m + 13)
    xf, yf, zf, h_user, v_user, side = (p[i * m:(i + 1) * m] for i in range(len(names)))
    x0, y0, line, g, dx, dy, dz, ox, oy, oz, clear, w_jump, w_spread = (
        p[6 * m + i] for i in range(13))
    delta = ca.vertcat(dx, dy, dz)
    verts = [(xf[0], zf[0] + h0)] + [(xs[k], zv[k]) for k in range(n)] + [(xf[m - 1],
                                                                           zf[m - 1] + hn)]
    a, c = [], []
    for k in range(m):
        (xa, za), (xb, zb) = verts[k], verts[k + 1]
        a.append((zb - za) / (xb - xa))
        c.append(za - a[k] * xa)
    z_apex = ca.vertcat(*[a[k] * xf[k] + c[k] - zf[k] for k in range(m)])
    g_eq = [w[k] ** 2 * z_apex[k] - g for k in range(m)]
    g_eq += [v[k] ** 2 + w[k] ** 2 * (xs[k] - xf[k]) ** 2 - v[k + 1] ** 2
             - w[k + 1] ** 2 * (xs[k] - xf[k + 1]) ** 2 for k in range(n)]
    frac = [(xs[k] - xf[k]) / (xf[k + 1] - xf[k]) for k in range(n)]
    xds = [ca.sqrt(v[k] ** 2 + w[k] ** 2 * (xs[k] - xf[k]) ** 2) for k in range(n)]
    jumps = [(a[k + 1] - a[k]) * xds[k] for k in range(n)]

    def off(s: ca.SX) -> ca.SX:  # hip joint offsets are mirror images across the sagittal plane
        return ca.vertcat(ox, s * oy, oz)

    def foot(k: int) -> ca.SX:
        return ca.vertcat(xf[k], yf[k], zf[k])

    reach = []
    for k in range(n):
        hip = ca.vertcat(xs[k], line, zv[k]) - delta
        reach += [ca.sumsqr(foot(k) - hip - off(side[k])),
                  ca.sumsqr(foot(k + 1) - hip - off(side[k + 1]))]
    hip0 = ca.vertcat(x0, y0, a[0] * x0 + c[0]) - delta
    swing0 = ca.vertcat(xf[0] - (xf[1] - xf[0]), 2 * line - yf[0], 0)
    reach += [ca.sumsqr(foot(0) - hip0 - off(side[0])), ca.sumsqr(swing0 - hip0 - off(-side[0]))]
    for k in range(n):  # mid-step: stance and swing legs over the stance foot
        hip = ca.vertcat(xf[k], line, zf[k] + z_apex[k]) - delta
        prev_z = zf[k - 1] if k > 0 else 0.0
        top = ca.fmax(ca.fmax(prev_z, zf[k]), zf[k + 1]) + clear
        ankle = ca.vertcat(xf[k], line - side[k] * (yf[k] - line), top)
        reach += [ca.sumsqr(foot(k) - hip - off(side[k])),
                  ca.sumsqr(ankle - hip - off(-side[k]))]
    reach_n = len(reach)
    headroom = [zf[k] + z_apex[k] - dz + oz - (ca.fmax(ca.fmax(zf[k - 1] if k > 0 else 0.0,
                                                                zf[k]), zf[k + 1]) + clear)
                for k in range(n)]
    g_all = ca.vertcat(*g_eq, *frac, z_apex, *[r for r in reach], *headroom,
                       *[jumps[k] - slack[k] for k in range(n)],
                       *[jumps[k] + slack[k] for k in range(n)])
    cost = (ca.sumsqr(z_apex - h_user) / HEIGHT_SCALE**2
            + ca.sumsqr(v - v_user) / SPEED_SCALE**2 + w_jump * ca.sum1(slack)
            + w_spread * ca.sumsqr(slack))
    nlp = {"x": x, "p": p, "f": cost, "g": g_all}
    opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
            "ipopt.tol": 1e-10, "ipopt.constr_viol_tol": 1e-10, "ipopt.max_iter": 200}
    solver = ca.nlpsol(f"keyframe_optimization_{m}", "ipopt", nlp, opts)
    quantities = ca.Function(f"keyframe_quantities_{m}", [x, p],
                             [ca.vertcat(*a), ca.vertcat(*c), z_apex, ca.vertcat(*jumps),
                              ca.vertcat(*reach), ca.vertcat(*frac), ca.vertcat(*headroom)],
                             ["x", "p"], ["a", "c", "z_apex", "jumps", "reach", "fraction",
                                          "headroom"])
    return solver, quantities, reach_n


def optimize_keyframes(pl: Planner, kf: Keyframes, reach: LegReach) -> KeyframeResult:
    """Choose keyframes the legs can walk, closest to ``kf`` (module docstring).

    The verbatim keyframes are kept (``changed`` False) when their plan meets every
    condition; explicit user surfaces are kept as given.

    Args:
        pl: Planner settings (bounds, margin, ż jump limit, walking line, first stance).
        kf: The user's keyframes (the last is the landing target).
        reach: The legs' geometry.

    Raises:
        PlanningError: If the verbatim keyframes do not plan (Algorithm 1's error: the
            optimization reshapes walkable keyframes, it does not repair inconsistent ones).
        UnreachableError: If no keyframes within the bounds keep the legs within reach, or the
            keyframes need changing and a CoM height is outside the bounds; the message names
            the step (and the leg).
    """
    m, n = len(kf.foot_x), len(kf.foot_x) - 1
    solver, quantities, reach_n = _solver(m)  # built once per M (not timed) ...
    algorithm1(m)  # ... as is Algorithm 1's Function
    start = time.perf_counter()
    first = _SIDE[pl.first_stance]
    sides = np.array([first * (-1) ** k for k in range(m)])
    line, half = pl.initial_y, 0.5 * pl.step_width
    xf, zf = np.array(kf.foot_x), np.array(kf.terrain_height)
    off = reach.hip_offset_left
    right = reach.hip_offset_right
    if not np.allclose(right, (off[0], -off[1], off[2]), atol=1e-9):
        raise UnreachableError(f"keyframe optimization: hip joints {off} and {right} m are not "
                               "mirror images across the sagittal plane")
    p = np.r_[xf, line + sides * half, zf, kf.com_height, kf.apex_velocity, sides,
              pl.initial_x, pl.initial_y, line, pl.gravity, *reach.com_offset, *off,
              reach.clearance, JUMP_PENALTY, JUMP_SPREAD]
    h = np.clip(np.asarray(kf.com_height, float), pl.com_height_min, pl.com_height_max)
    v_user = np.asarray(kf.apex_velocity, float)
    v_lo = np.maximum(v_user - pl.apex_velocity_change, 0.5 * v_user)
    v_hi = v_user + pl.apex_velocity_change
    verbatim = plan_keyframes(pl, kf)  # keyframes Algorithm 1 rejects stay rejected
    xs0 = np.array([s.switch_state[0] for s in verbatim.steps])
    zv0 = np.array([s.switch_state[2] for s in verbatim.steps])
    w0 = np.array([s.omega for s in verbatim.steps] + [verbatim.next_omega])
    heights = _apex_heights(verbatim)
    x_verbatim = np.r_[heights[0], heights[-1], zv0, verbatim.keyframes.apex_velocity, w0,
                       xs0, np.zeros(n)]
    q = dict(zip(("a", "c", "z_apex", "jumps", "reach", "fraction", "headroom"),
                 (np.array(o).ravel() for o in quantities(x_verbatim, p)), strict=True))
    reasons = _violations(pl, reach, m, q)
    if not reasons:
        return KeyframeResult(kf, False, (), (), tuple(_jumps(verbatim)),
                              tuple(_jumps(verbatim)), "verbatim", time.perf_counter() - start)
    if any(s is not None for s in kf.surfaces):
        raise UnreachableError("keyframe optimization: explicit CoM surfaces are kept as "
                               "given; with them " + "; ".join(reasons))
    for k, hk in enumerate(kf.com_height):
        if not pl.com_height_min <= hk <= pl.com_height_max:
            raise UnreachableError(f"step {k + 1}: com_height = {hk:g} m is outside the keyframe "
                                   f"optimization's [{pl.com_height_min:g}, "
                                   f"{pl.com_height_max:g}] m (planner.com_height_min/max), "
                                   f"and the keyframes as written fail: {reasons[0]}")
    guess = np.r_[h[0], h[-1], zv0, v_user, w0, xs0, np.zeros(n)]
    margin, headroom = pl.reach_margin, pl.swing_headroom
    lo_r, hi_r = (reach.reach_min + margin) ** 2, (reach.reach_max - margin) ** 2
    inf = np.inf
    # The walk starts from the first apex height: it may come down, not rise (a higher start,
    # which the ż limit picks on uneven_terrain, straightens the stance leg, and the enforced
    # walk from small initial errors then leaves a hip roll limit).
    h0_lo = max(pl.com_height_min, h[0] - FIRST_HEIGHT_DROP)
    lbx = np.r_[h0_lo, pl.com_height_min, np.full(n, -inf), v_lo,
                np.full(m, 0.5), np.full(n, -inf), np.zeros(n)]
    ubx = np.r_[h[0], pl.com_height_max, np.full(n, inf), v_hi,
                np.full(m, 20.0), np.full(n, inf), np.full(n, inf)]
    j = pl.zdot_jump_max
    lbg = np.r_[np.zeros(m + n), np.full(n, pl.switch_fraction_min),
                np.full(m, pl.com_height_min), np.full(reach_n, lo_r),
                np.full(n, headroom), np.full(n, -inf), np.full(n, -j)]
    ubg = np.r_[np.zeros(m + n), np.full(n, pl.switch_fraction_max),
                np.full(m, pl.com_height_max), np.full(reach_n, hi_r), np.full(n, inf),
                np.full(n, j), np.full(n, inf)]
    sol = solver(x0=guess, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    stats = solver.stats()
    status = str(stats.get("return_status", "unknown"))
    xo = np.array(sol["x"]).ravel()
    a, c, z_apex, jumps, reach_sq, _, head = (np.array(o).ravel()
                                              for o in quantities(xo, p))
    if not stats.get("success", False):
        q = {"a": a, "c": c, "z_apex": z_apex, "jumps": np.zeros(n), "reach": reach_sq,
             "fraction": np.full(n, pl.switch_fraction_min), "headroom": head}
        why = _violations(pl, reach, m, q) or [f"solver status {status}"]
        raise UnreachableError(f"keyframe optimization ({status}): no CoM heights in "
                               f"[{pl.com_height_min:g}, {pl.com_height_max:g}] m and apex "
                               f"velocities within {pl.apex_velocity_change:g} m/s of the "
                               f"keyframes' keep the legs within reach; "
                               f"closest: {why[0]}")
    v = xo[2 + n:2 + n + m]
    xs = xo[2 + n + 2 * m:2 + 2 * n + 2 * m]
    new = dataclasses.replace(kf, apex_velocity=tuple(float(x) for x in v),
                              com_height=tuple(float(z) for z in z_apex),
                              surfaces=tuple((float(a[k]), 0.0, float(c[k])) for k in range(m)))
    changes = tuple(KeyframeChange(k + 1, (float(heights[k]), float(z_apex[k])),
                                   (float(kf.apex_velocity[k]), float(v[k])),
                                   None if k == n else (float(xs0[k]), float(xs[k])))
                    for k in range(m))
    return KeyframeResult(new, True, tuple(reasons), changes, tuple(_jumps(verbatim)),
                          tuple(float(abs(x)) for x in jumps), status,
                          time.perf_counter() - start)


def _apex_heights(p: Plan) -> list[float]:
    surf = [s.surface for s in p.steps] + [p.next_surface]
    feet = [s.foot for s in p.steps] + [p.next_foot]
    return [s[0] * f[0] + s[1] * f[1] + s[2] - f[2] for s, f in zip(surf, feet, strict=True)]
