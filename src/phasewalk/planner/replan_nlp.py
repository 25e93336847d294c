r"""Re-planning after a disturbance (Section 4.2) as one CasADi NLP over an H-step horizon.

At time t the robot is in step k on its surface S_k above its fixed stance foot, with the
measured CoM state (x, y, ẋ, ẏ). Its current curve is the one through that state,
ẋ_apex,k² = ẋ² − ω_k² (x − x_foot,k)² (Eq. 4, orbital energy). The NLP re-designs the H
keyframes k+1..k+H; keyframe k+H+1 onwards are the original ones again, *including their CoM
planes*, so from step k+H+1 on the phase-space plan is the original one (only shifted in time):
that is what "rejoins the original keyframes within the horizon" means here.

Variables, per re-planned step i = 1..H: the plane (a_i, c_i) of Eq. 3 (b_i kept), ω_i, and —
by strategy (:class:`~phasewalk.problem.ReplanStrategy`) — the foot x_foot,i (KEYFRAME,
SWITCHING_INSTANT, COMBINED) and the apex velocity ẋ_apex,i (KEYFRAME, COM_SURFACE,
COMBINED). The planes must join the CoM path, so they are always variables; COM_SURFACE and
COMBINED re-design them (Δω_i costs w_ω), the other strategies let them only follow (Δω_i
costs 100 w_ω). COM_SURFACE keeps the footholds: the new surface sets how the extra (or
missing) energy of the disturbed state carries into step k+1, and the apex velocity of that
step follows from it (Eq. 4's orbital energy through the new switch), at the cost of its
deviation from the keyframe's — a surface alone, with the apex velocity held, is left with no
freedom once the landing is (nearly) fixed, which a push late in the swing does (below).

Constraints:

* Eq. 5: ω_i² (a_i x_foot,i + b_i y_foot,i + c_i − z_foot,i) = g.
* Switches: x_sw,j is the intersection of curves j and j+1 (keyframe map Φ, Eq. 9), strictly
  between the feet, and x_sw,0 ahead of the measured x; the CoM planes meet there
  (continuity of z at each switch, j = 0..H, against the fixed current and rejoin planes).
* Lateral synchronization (Fig. 7a): each re-planned lateral foot is the closed form of
  :func:`~phasewalk.planner.lateral_placement` for the new step durations; step widths in
  [step_width_min, step_width_max].
* Bounds: step lengths touching a re-planned foot, ω_i and ẋ_apex,i within the problem's
  :class:`~phasewalk.problem.Replanning` bounds.
* Swing reach (when the current swing-ankle position p_Sw(t) is given): the swing foot is
  under way towards foot k+1 and must still get there before it lands,

      (v̄_Sw (ζ_k − t))² ≥ ‖p_foot,k+1 − p_Sw(t)‖²,

  with v̄_Sw = ``Replanning.swing_speed_max`` the average swing-ankle speed the leg can sustain
  (a straight-line bound on the remaining swing), or the average speed the nominal swing needs
  to reach its foothold ``p_foot,k+1`` on time if that is more: the plan in effect is always
  within reach. It limits the displacement of foot k+1 and
  the advance of the landing instant together, by the swing time that is left: early in a
  step the NLP may move foot k+1 and the switch freely; late in a swing it keeps foot k+1
  (nearly) where it is and lands (nearly) on time, and the disturbance is absorbed by the
  quantities of step k+1 the strategy frees — the apex velocity ẋ_apex,k+1 (KEYFRAME), the
  surface ω_k+1 and the apex velocity (COM_SURFACE) — and by the keyframes after it for
  H > 1, i.e. the re-plan
  effectively starts at step k+1 (Section 4.2: the strategy depends on "the occurrence
  instant of the disturbance"). Foot k+1's lateral position, which the synchronization
  ties to the step durations, counts in the distance as well.

Cost: Σ_i w_x (Δx_foot,i)² + w_v (Δẋ_apex,i)² + w_ω (Δω_i)² + w_ζ (ζ_k − ζ_k^nom)², deviations
from the original keyframes and the nominal landing instant of the current step (the swing
foot is under way towards it). With the steps beyond H at their originals, a horizon H+1
contains every H-step re-plan, so a larger horizon never costs more.

Everything is smooth SX (no callbacks), so the same NLP runs with ``sqpmethod``/``qrqp`` and can
be code-generated. The NLP is built once per (H, strategy, solver); its parameters are packed
by name (:func:`replan_parameters`, :func:`pack_parameters`). Solving it, with the warm start,
is :class:`phasewalk.planner.replan.ReplanSolver`'s.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import casadi as ca
import numpy as np

from phasewalk.kkt import nlp_certificate
from phasewalk.packing import pack
from phasewalk.planner import pipm
from phasewalk.planner.keyframes import keyframe_map, lateral_placement
from phasewalk.problem import ReplanStrategy

__all__ = ["FREE", "ReplanNLP", "pack_parameters", "replan_parameters", "replan_solver"]

_MARGIN = 1e-3  # [m] how far a switch must stay from the feet and from the measured state
# Without a surface strategy the planes only follow the CoM path; their ω is held near the
# original 100 times harder than a re-designed surface's.
_FOLLOW = 100.0
FREE = {ReplanStrategy.KEYFRAME: (True, True, False),
         ReplanStrategy.SWITCHING_INSTANT: (True, False, False),
         ReplanStrategy.COM_SURFACE: (False, True, True),
         ReplanStrategy.COMBINED: (True, True, True)}  # (foot x, apex velocity, ω in cost)


@dataclass(frozen=True, slots=True)
class ReplanNLP:
    """One built re-planning NLP.

    Attributes:
        solver: The ``nlpsol`` Function (inputs x0, p, lbx, ubx, lbg, ubg, lam_x0, lam_g0).
        outputs: Function ``replan_outputs`` (``w``, ``p``) → ``x_foot``, ``apex_velocity``,
            ``omega``, ``planes`` (H × 3 rows a, b, c), ``landing_instant``, ``step_length``,
            ``step_width``: the re-planned quantities of a solution.
        variables: Names of the decision variables, in order (e.g. ``x_foot_1``).
        n_equalities: Rows of g that are equalities (Eq. 5 and plane continuity).
        n_lengths: Step-length rows of g (bounded by step_length_min/max).
        n_widths: Step-width rows of g (bounded by step_width_min/max).
        lbg_switch: Lower bounds of the switch-placement rows (the last one is the swing-reach
            row, see ``reach_row``).
        ubg_switch: Upper bounds of the switch-placement rows.
        reach_row: Index in g of the swing-reach row (inactive when its lower bound is −∞).
        certificate: KKT residuals of the NLP (:func:`phasewalk.codegen.nlp_certificate`),
            used to accept the output of a replacement solver Function.
    """

    solver: ca.Function
    outputs: ca.Function
    variables: tuple[str, ...]
    n_equalities: int
    n_lengths: int
    n_widths: int
    lbg_switch: tuple[float, ...]
    ubg_switch: tuple[float, ...]
    reach_row: int
    certificate: ca.Function | None = None


def replan_parameters(horizon: int) -> tuple[tuple[str, int], ...]:
    """Names and sizes of the re-planning NLP's parameter vector p, in order.

    ``time`` t [s]; the measured CoM ``com_x``, ``com_y`` [m], ``com_xd``, ``com_yd`` [m/s];
    the current ``foot`` (x, y, z) [m] and its ``plane`` (a, b, c); per keyframe i = 1..H+1
    ``keyframe_<i>`` = (x_foot [m], z_foot [m], ẋ_apex [m/s], a, b, c, ω [1/s]) of the plan in
    effect; the nominal ``landing_instant`` ζ_k^nom [s]; ``y_line`` [m]; ``side`` of step k's
    stance (+1 left); ``weights`` (w_x, w_v, w_ω, w_ζ); the swing-ankle position
    ``swing_foot`` p_Sw(t) [m] and ``swing_speed`` v̄_Sw [m/s] of the reach row.

    Args:
        horizon: H ≥ 1.
    """
    return (("time", 1), ("com_x", 1), ("com_y", 1), ("com_xd", 1), ("com_yd", 1),
            ("foot", 3), ("plane", 3),
            *((f"keyframe_{i}", 7) for i in range(1, horizon + 2)),
            ("landing_instant", 1), ("y_line", 1), ("side", 1), ("weights", 4),
            ("swing_foot", 3), ("swing_speed", 1))


def pack_parameters(horizon: int, values: dict[str, object]) -> np.ndarray:
    """The parameter vector p from named values (:func:`replan_parameters`).

    Raises:
        ProblemError: If a name is missing or has the wrong number of entries.
    """
    return pack(replan_parameters(horizon), values, "replan parameters")


def _unpack(p: ca.SX, horizon: int) -> dict[str, ca.SX]:
    named, i = {}, 0
    for name, size in replan_parameters(horizon):
        named[name] = p[i:i + size] if size > 1 else p[i]
        i += size
    return named


@dataclass(slots=True)
class _Horizon:
    """The horizon's per-step quantities j = 0..H+1 (0 the current step, H+1 the rejoin)."""

    xf: list[ca.SX]
    zf: list[ca.SX]
    va: list[ca.SX]
    om: list[ca.SX]
    planes: list[ca.SX]
    names: list[str]
    w: list[ca.SX]


def _horizon(par: dict[str, ca.SX], h: int, strategy: ReplanStrategy, gravity: float
             ) -> _Horizon:
    """Decision variables and fixed quantities of the horizon (module docstring)."""
    free_x, free_v, _ = FREE[strategy]
    foot0, plane0 = par["foot"], par["plane"]
    w0 = ca.sqrt(gravity / pipm.apex_height()(plane0, foot0))
    va0 = ca.sqrt(par["com_xd"] ** 2 - w0**2 * (par["com_x"] - foot0[0]) ** 2)
    hz = _Horizon([foot0[0]], [foot0[2]], [va0], [w0], [plane0], [], [])

    def var(name: str) -> ca.SX:
        v = ca.SX.sym(name)
        hz.names.append(name)
        hz.w.append(v)
        return v

    for i in range(1, h + 1):
        o = par[f"keyframe_{i}"]
        hz.xf.append(var(f"x_foot_{i}") if free_x else o[0])
        hz.zf.append(o[1])
        hz.va.append(var(f"apex_velocity_{i}") if free_v else o[2])
        hz.planes.append(ca.vertcat(var(f"a_{i}"), o[4], var(f"c_{i}")))
        hz.om.append(var(f"omega_{i}"))
    r = par[f"keyframe_{h + 1}"]
    hz.xf.append(r[0])
    hz.zf.append(r[1])
    hz.va.append(r[2])
    hz.planes.append(r[3:6])
    hz.om.append(r[6])
    return hz


@dataclass(slots=True)
class _Rows:
    """Constraint rows of g by kind, with the bounds of the inequality rows."""

    eq: list[ca.SX]
    ineq: list[ca.SX]
    lb: list[float]
    ub: list[float]

    def add(self, row: ca.SX, lb: float, ub: float = ca.inf) -> None:
        self.ineq.append(row)
        self.lb.append(lb)
        self.ub.append(ub)


def _model(par: dict[str, ca.SX], hz: _Horizon, h: int, gravity: float
           ) -> tuple[_Rows, list[ca.SX], ca.SX, list[ca.SX]]:
    """Switches, durations, lateral feet and their rows: (rows, lateral feet, ζ_k, widths)."""
    xf, va, om, planes = hz.xf, hz.va, hz.om, hz.planes
    x0, y0, xd0, yd0 = par["com_x"], par["com_y"], par["com_xd"], par["com_yd"]
    rows = _Rows([], [], [], [])
    phi = keyframe_map()
    xs, ts, dur = [], [], []
    for j in range(h + 1):
        out = phi(va[j], xf[j], om[j], om[j + 1], xf[j + 1], va[j + 1])
        xs.append(out[2])
        ts.append(out[4])
        dur.append(out[5])
        # Switch strictly between the feet: both roots of Φ's quadratic well defined.
        rows.add(out[2] - xf[j], _MARGIN)
        rows.add(xf[j + 1] - out[2], _MARGIN)
        rows.add(va[j] ** 2 + om[j] ** 2 * (xf[j + 1] - xf[j]) ** 2 - va[j + 1] ** 2, 1e-6)
    rows.add(xs[0] - x0, _MARGIN)
    durations = [pipm.travel_time()(x0, xd0, xs[0], om[0], xf[0])]
    durations += [dur[j - 1] - ts[j - 1] + ts[j] for j in range(1, h + 1)]
    # Lateral: step 0 from the measured state about its fixed foot, then synchronized feet.
    foot0 = par["foot"]
    ch, sh = ca.cosh(om[0] * durations[0]), ca.sinh(om[0] * durations[0])
    y_sw = [foot0[1] + (y0 - foot0[1]) * ch + yd0 / om[0] * sh]
    yd = om[0] * (y0 - foot0[1]) * sh + yd0 * ch
    yk, yf, widths, side = y_sw[0], [foot0[1]], [], par["side"]
    for j in range(1, h + 1):
        yfj, yd = lateral_placement()(yk, yd, durations[j], om[j], par["y_line"])
        side = -side
        widths.append(side * (yfj - yf[-1]))
        yf.append(yfj)
        yk = par["y_line"]
        y_sw.append(yk)
    for j in range(1, h + 1):  # Eq. 5
        foot = ca.vertcat(xf[j], yf[j], hz.zf[j])
        rows.eq.append(om[j] ** 2 * pipm.apex_height()(planes[j], foot) - gravity)
    for j in range(h + 1):  # the planes meet at the switches
        gap = planes[j] - planes[j + 1]
        rows.eq.append(gap[0] * xs[j] + gap[1] * y_sw[j] + gap[2])
    zeta = par["time"] + durations[0]
    # Swing reach (module docstring): the last switch-placement row.
    reach = (par["swing_speed"] * (zeta - par["time"])) ** 2 \
        - ca.sumsqr(ca.vertcat(xf[1], yf[1], hz.zf[1]) - par["swing_foot"])
    rows.add(reach, 0.0)
    return rows, yf, zeta, widths


def _cost(par: dict[str, ca.SX], hz: _Horizon, h: int, strategy: ReplanStrategy,
          zeta: ca.SX) -> ca.SX:
    wx, wv, ww, wz = (par["weights"][i] for i in range(4))
    surface_cost = FREE[strategy][2]
    cost = wz * (zeta - par["landing_instant"]) ** 2
    for i in range(1, h + 1):
        o = par[f"keyframe_{i}"]
        cost += wx * (hz.xf[i] - o[0]) ** 2 + wv * (hz.va[i] - o[2]) ** 2
        cost += (ww if surface_cost else _FOLLOW * ww) * (hz.om[i] - o[6]) ** 2
    return cost


def _solver_options(solver: str) -> dict[str, object]:
    if solver == "ipopt":
        opts: dict[str, object] = {
            "ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
            "ipopt.tol": 1e-11, "ipopt.constr_viol_tol": 1e-11, "ipopt.max_iter": 200,
            "ipopt.warm_start_init_point": "yes", "ipopt.warm_start_bound_push": 1e-9,
            "ipopt.warm_start_mult_bound_push": 1e-9, "ipopt.mu_init": 1e-4,
            # lam_p (the cost's sensitivity to p) is read by nobody; CasADi computes it after
            # every solve, and after a failed one (NaN iterate: IPOPT's
            # Invalid_Number_Detected, e.g. a follow-up re-plan from a state whose orbital
            # energy is negative) it printed "Failed to calculate multipliers" to stderr.
            "calc_lam_p": False}
    else:
        opts = {"qpsol": "qrqp", "print_time": False, "print_header": False,
                "print_iteration": False, "print_status": False,
                # qrqp's default of 1000 active-set iterations per sub-problem lets a
                # stalling SQP take tens of ms per iteration (as phasewalk.codegen.QP_MAX_ITER)
                "qpsol_options": {"print_iter": False, "print_header": False,
                                  "print_info": False, "error_on_fail": False, "max_iter": 50},
                "tol_pr": 1e-11, "tol_du": 1e-9, "max_iter": 100, "error_on_fail": False}
    # Trial points off the feasible region can make an orbital energy negative (NaN square
    # roots); the line search rejects them, so CasADi's warning about each one is noise.
    opts["show_eval_warnings"] = False
    return opts


@functools.cache
def replan_solver(horizon: int, strategy: ReplanStrategy, gravity: float,
                  solver: str = "ipopt") -> ReplanNLP:
    r"""The re-planning NLP of the module docstring for one (H, strategy).

    Its parameters ``p`` are :func:`replan_parameters` (packed by :func:`pack_parameters`).
    The built NLP is immutable (warm starts live on :class:`ReplanSolver`), so it is shared
    between the callers of the same arguments.

    Args:
        horizon: H ≥ 1.
        strategy: Which keyframe quantities are free.
        gravity: g [m/s²].
        solver: ``"ipopt"`` or ``"sqpmethod"`` (with ``qrqp``).

    Returns:
        The NLP (:class:`ReplanNLP`).
    """
    h = horizon
    p = ca.SX.sym("p", sum(n for _, n in replan_parameters(h)))
    par = _unpack(p, h)
    hz = _horizon(par, h, strategy, gravity)
    rows, yf, zeta, widths = _model(par, hz, h, gravity)
    xf = hz.xf
    lengths = [xf[j + 1] - xf[j] for j in range(h + 1)] if FREE[strategy][0] else []
    w = ca.vertcat(*hz.w)
    g = ca.vertcat(*rows.eq, *rows.ineq, *lengths, *widths)
    nlp = {"x": w, "p": p, "f": _cost(par, hz, h, strategy, zeta), "g": g}
    nlp_solver = ca.nlpsol(f"replan_h{h}_{strategy.value}", solver, nlp, _solver_options(solver))
    reader = ca.Function("replan_outputs", [w, p],
                         [ca.vertcat(*xf[1:h + 1]), ca.vertcat(*hz.va[1:h + 1]),
                          ca.vertcat(*hz.om[1:h + 1]), ca.horzcat(*hz.planes[1:h + 1]).T, zeta,
                          ca.vertcat(*lengths) if lengths else ca.DM.zeros(0, 1),
                          ca.vertcat(*widths)],
                         ["w", "p"], ["x_foot", "apex_velocity", "omega", "planes",
                                      "landing_instant", "step_length", "step_width"])
    return ReplanNLP(nlp_solver, reader, tuple(hz.names), len(rows.eq), len(lengths),
                     len(widths), tuple(float(v) for v in rows.lb),
                     tuple(float(v) for v in rows.ub), len(rows.eq) + len(rows.ineq) - 1,
                     nlp_certificate(nlp, f"replan_kkt_h{h}_{strategy.value}"))


