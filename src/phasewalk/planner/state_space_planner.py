r"""Algorithm 1 as one symbolic ``casadi.Function`` of the keyframe parameters.

:func:`algorithm1` builds, for M keyframes (N = M − 1 walked steps), the whole nominal plan as
one SX Function: the switch states of the keyframe map Φ (Def. 4), the landing instants ζ_k,
the synchronized lateral foot placements, the constructed CoM surfaces and ω_k (Eq. 5), and
p_CoM(t). The conventions are those of :mod:`phasewalk.planner.keyframes` (which evaluates this
Function numerically and checks its outputs).

Constructed surfaces depend on the switch positions and the switch positions on ω, so the
construction is a fixed point; the Function unrolls ``FIXED_POINT_ITERATIONS`` iterations of
it (it contracts by about two orders of magnitude per iteration on the bundled problems) and
reports the last change of ω, ``fixed_point_change``, for the caller to check. With every
surface explicit the iteration is exact after the first pass. Unrolled, the plan is a plain
expression graph: it can be differentiated (the keyframe optimization uses it to check its
result) and generated as C.

Two start modes share the Function (input ``from_state``):

* 0 — a plan from t0: ẋ(t0) is on step 1's phase curve, ẏ(t0) is solved so the lateral CoM
  crosses the walking line at ζ_1.
* 1 — a re-plan from a CoM state (x0, y0, ẋ0, ẏ0): step 1's apex velocity is replaced by that
  of the curve through the state, ẋ_apex² = ẋ0² − ω_1² (x0 − x_foot,1)².

Module cache: each Function here is a symbolic template of its size M (or of nothing), built
once and immutable; keyframes enter as its inputs.
"""

from __future__ import annotations

import functools

import casadi as ca

from phasewalk.planner import pipm

__all__ = ["FIXED_POINT_ITERATIONS", "INPUTS", "OUTPUTS", "algorithm1", "com_function",
           "keyframe_map", "lateral_placement"]

FIXED_POINT_ITERATIONS = 25
"""Unrolled iterations of the surface-construction fixed point."""

INPUTS = ("foot_x", "terrain_height", "apex_velocity", "com_height", "surfaces", "explicit",
          "first_side", "y_line", "step_width", "first_foot_y", "x0", "y0", "xd0", "yd0",
          "from_state", "t0", "gravity", "t")
"""Input names of :func:`algorithm1`, in order."""

OUTPUTS = ("feet", "surfaces_out", "omega", "apex_velocity_out", "x_switch", "xd_switch",
           "y_switch", "yd_switch", "t_end", "start_state", "switch_state", "exists",
           "surface_gap", "z_apex", "fixed_point_change", "z_apex_initial", "exists_initial",
           "p", "v", "a")
"""Output names of :func:`algorithm1`, in order."""


@functools.cache
def keyframe_map() -> ca.Function:
    r"""The keyframe map Φ of Def. 4 (Eq. 9) with zero torso torques.

    (ẋ_apex,q+1, x_foot,q+1) = Φ(ẋ_apex,q, x_foot,q, u), u = (ω_q, ω_q+1, x_foot,q+1,
    ẋ_apex,q+1). The switch is the intersection of ẋ² = ẋ_apex,q² + ω_q² (x − x_foot,q)² with
    the next curve, the root of an increasing quadratic between the feet (numerically stable
    form). ``next_apex_velocity`` is the apex velocity reached on the next curve from the
    switch state, equal to the keyframe when the switch exists.

    Returns:
        Function ``keyframe_map``: inputs ``apex_velocity`` [m/s], ``x_foot`` [m], ``omega``,
        ``omega_next`` [1/s], ``x_foot_next`` [m], ``apex_velocity_next`` [m/s]; outputs
        ``next_apex_velocity`` [m/s], ``next_x_foot`` [m], ``x_switch`` [m], ``xd_switch``
        [m/s], ``t_switch`` (apex q → switch) [s], ``duration`` (apex q → apex q+1) [s],
        ``exists`` (1 when the curves cross between the feet, else 0).
    """
    v, xf, w, wn, xfn, vn = (ca.SX.sym(n) for n in ("apex_velocity", "x_foot", "omega",
                                                    "omega_next", "x_foot_next",
                                                    "apex_velocity_next"))
    length = xfn - xf
    qa, qb, qc = w**2 - wn**2, 2 * wn**2 * length, v**2 - vn**2 - wn**2 * length**2
    d = -2 * qc / (qb + ca.sqrt(qb**2 - 4 * qa * qc))
    xs = xf + d
    xds = ca.sqrt(v**2 + w**2 * d**2)
    vreach = ca.sqrt(xds**2 - wn**2 * (xs - xfn) ** 2)
    ts = ca.asinh(w * d / v) / w
    dur = ts + ca.asinh(wn * (xfn - xs) / vn) / wn
    exists = ca.logic_and(qc < 0, v**2 + w**2 * length**2 - vn**2 > 0)
    return ca.Function("keyframe_map", [v, xf, w, wn, xfn, vn],
                       [vreach, xfn, xs, xds, ts, dur, exists],
                       ["apex_velocity", "x_foot", "omega", "omega_next", "x_foot_next",
                        "apex_velocity_next"],
                       ["next_apex_velocity", "next_x_foot", "x_switch", "xd_switch",
                        "t_switch", "duration", "exists"])


@functools.cache
def lateral_placement() -> ca.Function:
    r"""Lateral foot placement that brings the lateral CoM to y_line after a step of duration T.

    From y(T) = y_f + (y_0 − y_f) cosh ωT + ẏ_0/ω sinh ωT = y_line (flow of Eq. 4):
    y_f = (y_0 cosh ωT + ẏ_0/ω sinh ωT − y_line)/(cosh ωT − 1); ``yd1`` is ẏ(T). Starting on
    the line it gives y_f − y_line = (ẏ_0/ω) coth(ωT/2) and ẏ(T) = −ẏ_0.

    Returns:
        Function ``lateral_placement``: inputs ``y0`` [m], ``yd0`` [m/s], ``duration`` [s],
        ``omega`` [1/s], ``y_line`` [m]; outputs ``y_foot`` [m], ``yd1`` [m/s].
    """
    y0, yd0, T, w, yl = (ca.SX.sym(n) for n in ("y0", "yd0", "duration", "omega", "y_line"))
    ch, sh = ca.cosh(w * T), ca.sinh(w * T)
    yf = (y0 * ch + yd0 / w * sh - yl) / (ch - 1)
    yd1 = w * (y0 - yf) * sh + yd0 * ch
    return ca.Function("lateral_placement", [y0, yd0, T, w, yl], [yf, yd1],
                       ["y0", "yd0", "duration", "omega", "y_line"], ["y_foot", "yd1"])


def _surfaces(xf: ca.SX, zf: ca.SX, h: ca.SX, given: ca.SX, e: ca.SX, xs: list[ca.SX],
              ys: list[ca.SX], m: int) -> tuple[list[ca.SX], list[ca.SX]]:
    """Per keyframe (a, b, c): the given surface where ``e`` = 1, else the plane through the
    path's vertices at the switches (vertex on a given neighbour, preferring the left one, or
    on the chord between the apex points); and the gaps of given neighbours at the switches."""
    apex = [(xf[k], zf[k] + h[k]) for k in range(m)]
    on = [lambda x, y, k=k: given[0, k] * x + given[1, k] * y + given[2, k] for k in range(m)]
    zs, gaps = [], []
    for k in range(m - 1):
        (xa, za), (xb, zb) = apex[k], apex[k + 1]
        chord = za + (zb - za) * (xs[k] - xa) / (xb - xa)
        left, right = on[k](xs[k], ys[k]), on[k + 1](xs[k], ys[k])
        zs.append(e[k] * left + (1 - e[k]) * (e[k + 1] * right + (1 - e[k + 1]) * chord))
        gaps.append(e[k] * e[k + 1] * (left - right))
    out = []
    for k in range(m):
        pa = (xs[k - 1], zs[k - 1]) if k > 0 else apex[k]
        pb = (xs[k], zs[k]) if k < m - 1 else apex[k]
        slope = (pb[1] - pa[1]) / (pb[0] - pa[0])
        built = ca.vertcat(slope, 0, pa[1] - slope * pa[0])
        out.append(e[k] * given[:, k] + (1 - e[k]) * built)
    return out, gaps


def _z_apex(surf: ca.SX, foot: tuple[ca.SX, ca.SX, ca.SX]) -> ca.SX:
    return surf[0] * foot[0] + surf[1] * foot[1] + surf[2] - foot[2]


@functools.cache
def algorithm1(m: int) -> ca.Function:
    r"""Algorithm 1 for M = ``m`` keyframes as one Function.

    Args:
        m: Number of keyframes M ≥ 2 (the last one is the landing target).

    Returns:
        Function ``algorithm1_<m>`` with inputs (M-vectors unless noted) ``foot_x`` [m],
        ``terrain_height`` [m], ``apex_velocity`` [m/s], ``com_height`` [m], ``surfaces``
        (3×M, (a, b, c) per keyframe, used where ``explicit`` is 1), ``explicit`` (1 = given
        surface, 0 = constructed), ``first_side`` (+1 left, −1 right stance of step 1),
        ``y_line`` [m], ``step_width`` [m], ``first_foot_y`` [m], ``x0``, ``y0`` [m], ``xd0``,
        ``yd0`` [m/s] (used with ``from_state`` = 1), ``from_state`` (0/1), ``t0`` [s],
        ``gravity`` [m/s²], ``t`` [s] (where p_CoM is evaluated); outputs ``feet`` (3×M) [m],
        ``surfaces_out`` (3×M), ``omega`` (M) [1/s], ``apex_velocity_out`` (M) [m/s],
        ``x_switch``, ``xd_switch``, ``y_switch``, ``yd_switch`` (N) [m, m/s], ``t_end`` (N,
        ζ_k) [s], ``start_state``, ``switch_state`` (6×N) [m, m/s], ``exists`` (N, Φ's
        switch lies between the feet), ``surface_gap`` (N, given neighbours' height difference
        at the switch) [m], ``z_apex`` (M) [m], ``fixed_point_change`` (largest |Δω| of the
        last iteration) [1/s], ``z_apex_initial`` (M, on the surfaces the iteration starts
        from) [m], ``exists_initial`` (N, ``exists`` of the first iteration), ``p``, ``v``,
        ``a`` (3): p_CoM(t), ṗ_CoM(t), p̈_CoM(t).
    """
    if m < 2:
        raise ValueError(f"algorithm1: m = {m} keyframes, need at least 2")
    ins = [ca.MX.sym(name, m) for name in INPUTS[:4]] + [ca.MX.sym("surfaces", 3, m),
                                                       ca.MX.sym("explicit", m)]
    ins += [ca.MX.sym(name) for name in INPUTS[6:]]
    params = ins[:-1]  # all but t
    initial, step, assemble = _initial(m), _iteration(m), _assemble(m)
    z_initial = initial(*params)
    w = ca.sqrt(params[-1] / z_initial)
    first = None
    for _ in range(FIXED_POINT_ITERATIONS):
        out = step(w, *params)
        first = out if first is None else first
        change = ca.mmax(ca.fabs(out[0] - w))
        w = out[0]
    _, v, xdot0, ydot0, xs, xds, ys, yds, T, yf, surf, gaps, exists, z_apex = out
    xf, zf, t0, t = params[0], params[1], params[15], ins[-1]
    feet, starts, switches, t_end, p_, v_, a_ = assemble(w, xdot0, ydot0, xs, xds, ys, yds, T,
                                                         yf, surf, xf, zf, params[10],
                                                         params[11], t0, t)
    outs = [feet, surf, w, v, xs, xds, ys, yds, t_end, starts, switches, exists, gaps, z_apex,
            change, z_initial, first[12], p_, v_, a_]
    # Built from MX calls (fast to construct), expanded to one SX graph (fast to evaluate).
    return ca.Function(f"algorithm1_{m}", ins, outs, list(INPUTS), list(OUTPUTS)).expand()


def _symbols(m: int) -> list[ca.SX]:
    """SX symbols of the inputs but ``t``: xf, zf, v, h, given, e, side0, line, width, fy0,
    x0, y0, xd0, yd0, mode, t0, g."""
    return ([ca.SX.sym(name, m) for name in INPUTS[:4]]
            + [ca.SX.sym("surfaces", 3, m), ca.SX.sym("explicit", m)]
            + [ca.SX.sym(name) for name in INPUTS[6:-1]])


def _pattern(m: int, side0: ca.SX, line: ca.SX, width: ca.SX, fy0: ca.SX) -> list[ca.SX]:
    return [fy0] + [line + side0 * (-1) ** k * 0.5 * width for k in range(1, m)]


@functools.cache
def _initial(m: int) -> ca.Function:
    """z_apex on the surfaces the iteration starts from (switches at mid-step, on the line)."""
    sym = _symbols(m)
    xf, zf, _, h, given, e, side0, line, width, fy0 = sym[:10]
    n = m - 1
    yf = _pattern(m, side0, line, width, fy0)
    surf, _ = _surfaces(xf, zf, h, given, e, [0.5 * (xf[k] + xf[k + 1]) for k in range(n)],
                        [line] * n, m)
    z = ca.vertcat(*[_z_apex(surf[k], (xf[k], yf[k], zf[k])) for k in range(m)])
    return ca.Function(f"algorithm1_initial_{m}", sym, [z])


@functools.cache
def _iteration(m: int) -> ca.Function:
    """One pass of the surface-construction fixed point: ω → Φ's switches, the landing
    instants, the lateral placements, the surfaces through the switches → ω."""
    n = m - 1
    w_sym = ca.SX.sym("omega", m)
    sym = _symbols(m)
    xf, zf, v_in, h, given, e, side0, line, width, fy0, x0, y0, xd0, yd0, mode, _, g = sym
    w = [w_sym[k] for k in range(m)]
    phi, travel, lateral = keyframe_map(), pipm.travel_time(), lateral_placement()
    yf = _pattern(m, side0, line, width, fy0)
    v = [v_in[k] for k in range(m)]
    v[0] = ca.if_else(mode > 0, ca.sqrt(xd0**2 - w[0] ** 2 * (x0 - xf[0]) ** 2), v_in[0])
    xdot0 = ca.if_else(mode > 0, xd0, ca.sqrt(v[0] ** 2 + w[0] ** 2 * (x0 - xf[0]) ** 2))
    maps = [phi(v[k], xf[k], w[k], w[k + 1], xf[k + 1], v[k + 1]) for k in range(n)]
    xs, xds = [o[2] for o in maps], [o[3] for o in maps]
    T = [travel(x0, xdot0, xs[0], w[0], xf[0])]
    T += [maps[k - 1][5] - maps[k - 1][4] + maps[k][4] for k in range(1, n)]
    ch, sh = ca.cosh(w[0] * T[0]), ca.sinh(w[0] * T[0])
    ydot0 = ca.if_else(mode > 0, yd0, w[0] * (line - yf[0] - (y0 - yf[0]) * ch) / sh)
    yk, ydk, ys, yds = y0, ydot0, [], []
    for k in range(n):
        if k > 0:
            yf[k] = lateral(yk, ydk, T[k], w[k], line)[0]
        ch, sh = ca.cosh(w[k] * T[k]), ca.sinh(w[k] * T[k])
        yk, ydk = (yf[k] + (yk - yf[k]) * ch + ydk / w[k] * sh,
                   w[k] * (yk - yf[k]) * sh + ydk * ch)
        # The placement puts y(ζ_k) on the walking line exactly; re-anchoring stops
        # round-off from growing by e^{ωT} per step along the unstable flow.
        yk = line if k > 0 else ca.if_else(mode > 0, yk, line)
        ys.append(yk)
        yds.append(ydk)
    surf, gaps = _surfaces(xf, zf, h, given, e, xs, ys, m)
    z_apex = [_z_apex(surf[k], (xf[k], yf[k], zf[k])) for k in range(m)]
    w_new = [ca.sqrt(g / z) for z in z_apex]
    outs = [ca.vertcat(*w_new), ca.vertcat(*v), xdot0, ydot0, ca.vertcat(*xs),
            ca.vertcat(*xds), ca.vertcat(*ys), ca.vertcat(*yds), ca.vertcat(*T),
            ca.vertcat(*yf), ca.horzcat(*surf), ca.vertcat(*gaps),
            ca.vertcat(*[o[6] for o in maps]), ca.vertcat(*z_apex)]
    return ca.Function(f"algorithm1_iteration_{m}", [w_sym, *sym], outs)


@functools.cache
def _assemble(m: int) -> ca.Function:
    """Feet, start and switch states, landing instants and p_CoM(t) of the converged pass."""
    n = m - 1
    w, yf, xf, zf = (ca.SX.sym(name, m) for name in ("omega", "y_foot", "foot_x", "terrain"))
    xs, xds, ys, yds, T = (ca.SX.sym(name, n) for name in ("xs", "xds", "ys", "yds", "T"))
    surf = ca.SX.sym("surfaces", 3, m)
    xdot0, ydot0, x0, y0, t0, t = (ca.SX.sym(name) for name in ("xdot0", "ydot0", "x0", "y0",
                                                                 "t0", "t"))
    planes = [surf[:, k] for k in range(m)]
    feet = [(xf[k], yf[k], zf[k]) for k in range(m)]
    starts, switches, t_end, t_k = [], [], [], t0
    state = ca.vertcat(x0, y0, planes[0][0] * x0 + planes[0][1] * y0 + planes[0][2], xdot0,
                       ydot0, planes[0][0] * xdot0 + planes[0][1] * ydot0)
    for k in range(n):
        starts.append(state)
        a, b, c = planes[k][0], planes[k][1], planes[k][2]
        switches.append(ca.vertcat(xs[k], ys[k], a * xs[k] + b * ys[k] + c, xds[k], yds[k],
                                   a * xds[k] + b * yds[k]))
        t_k = t_k + T[k]
        t_end.append(t_k)
        a, b, c = planes[k + 1][0], planes[k + 1][1], planes[k + 1][2]
        state = ca.vertcat(xs[k], ys[k], a * xs[k] + b * ys[k] + c, xds[k], yds[k],
                           a * xds[k] + b * yds[k])
    com = _com(starts, t_end, t0, [w[k] for k in range(m)], feet, planes, t)
    return ca.Function(f"algorithm1_assemble_{m}",
                       [w, xdot0, ydot0, xs, xds, ys, yds, T, yf, surf, xf, zf, x0, y0, t0, t],
                       [ca.horzcat(*[ca.vertcat(*f) for f in feet]), ca.horzcat(*starts),
                        ca.horzcat(*switches), ca.vertcat(*t_end), *com])


def com_function(starts: list[list[float]], t_end: list[float], t0: float,
                 omega: list[float], feet: list[tuple[float, float, float]],
                 surfaces: list[tuple[float, float, float]]) -> ca.Function:
    """The numeric plan's p_CoM(t) as a Function of t alone (the same expression as the
    ``p``, ``v``, ``a`` outputs of :func:`algorithm1`, with the plan's numbers as constants).

    Returns:
        Function ``com``: input ``t`` [s]; outputs ``p`` [m], ``v`` [m/s], ``a`` [m/s²].
    """
    t = ca.SX.sym("t")
    out = _com([ca.DM(s) for s in starts], list(t_end), t0, list(omega),
               [tuple(f) for f in feet], [ca.DM(s) for s in surfaces], t)
    return ca.Function("com", [t], out, ["t"], ["p", "v", "a"])


def _com(starts: list, t_end: list, t0: ca.SX | float, w: list, feet: list, surf: list,
         t: ca.SX) -> list[ca.SX]:
    """p_CoM(t), ṗ_CoM(t), p̈_CoM(t): step k's closed-form flow (Eq. 4, zero torques) on
    [ζ_{k−1}, ζ_k), the first and last steps' flows extended outside the plan."""
    # Zero torques: the flow does not depend on m and g (they only scale the torque terms).
    flow, zeros = pipm.pipm_flow(1.0, 1.0), ca.DM.zeros(3)
    out: list[ca.SX] | None = None
    for k in reversed(range(len(starts))):
        tk = t0 if k == 0 else t_end[k - 1]
        mine = list(flow(starts[k], t - tk, w[k], ca.vertcat(*feet[k]), surf[k], zeros))
        out = mine if out is None else [ca.if_else(t < t_end[k], mine[i], out[i])
                                        for i in range(3)]
    assert out is not None
    return out
