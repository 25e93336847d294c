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
be code-generated. The NLP is built once per (H, strategy, solver) and warm-started from the
last solution. :func:`replan` also takes a solver Function of the same signature (e.g. the
generated twin of the ``sqpmethod`` solver); its output, which carries no statistics, is
accepted by the KKT certificate :attr:`ReplanNLP.certificate`.
"""

from __future__ import annotations

import functools
import logging
import time
from dataclasses import dataclass, replace

import casadi as ca
import numpy as np
from scipy.optimize import brentq

from phasewalk.kkt import certify, nlp_certificate
from phasewalk.exceptions import PlanningError, ProblemError, ReplanError
from phasewalk.planner import pipm
from phasewalk.planner.keyframes import Keyframes, Plan, keyframe_map, lateral_placement
from phasewalk.planner.keyframes import plan_from_state as _plan_from_state
from phasewalk.problem import Planner, Push, Replanning, ReplanStrategy, Stance

__all__ = ["ReplanNLP", "ReplanResult", "ReplanWeights", "pushed_state", "replan",
           "replan_solver"]

_log = logging.getLogger(__name__)
_MARGIN = 1e-3  # [m] how far a switch must stay from the feet and from the measured state
# Without a surface strategy the planes only follow the CoM path; their ω is held near the
# original 100 times harder than a re-designed surface's.
_FOLLOW = 100.0
_FREE = {ReplanStrategy.KEYFRAME: (True, True, False),
         ReplanStrategy.SWITCHING_INSTANT: (True, False, False),
         ReplanStrategy.COM_SURFACE: (False, True, True),
         ReplanStrategy.COMBINED: (True, True, True)}  # (foot x, apex velocity, ω in cost)


@dataclass(frozen=True, slots=True)
class ReplanWeights:
    """Cost weights of the re-planning NLP.

    Attributes:
        foot_x: Weight of (Δx_foot)² [1/m²].
        apex_velocity: Weight of (Δẋ_apex)² [s²/m²].
        omega: Weight of (Δω)² [s²].
        landing_instant: Weight of (ζ_k − ζ_k^nom)² [1/s²].
    """

    foot_x: float = 100.0
    apex_velocity: float = 100.0
    omega: float = 1.0
    landing_instant: float = 400.0


@dataclass(frozen=True, slots=True)
class ReplanResult:
    """A solved re-plan.

    Attributes:
        plan: The new plan from the measured state (a :class:`~phasewalk.planner.Plan`).
        keyframes: The keyframes it was built from (current step first).
        strategy: The strategy used.
        horizon: H.
        cost: Optimal cost [-].
        status: Solver status string.
        iterations: Solver iterations.
        solve_time: Wall-clock time of the NLP solve [s].
    """

    plan: Plan
    keyframes: Keyframes
    strategy: ReplanStrategy
    horizon: int
    cost: float
    status: str
    iterations: int
    solve_time: float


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


def _n_params(h: int) -> int:
    return 11 + 7 * (h + 1) + 3 + 4 + 4


@functools.cache
def replan_solver(horizon: int, strategy: ReplanStrategy, gravity: float,
                  solver: str = "ipopt") -> ReplanNLP:
    r"""The re-planning NLP of the module docstring for one (H, strategy).

    Parameters ``p`` (in order): measured (t, x, y, ẋ, ẏ), current foot (x, y, z), its plane
    (a, b, c); per keyframe i = 1..H+1 (original values) x_foot, z_foot, ẋ_apex, a, b, c, ω;
    ζ_k^nom; y_line; side of step k's stance (+1 left); weights (w_x, w_v, w_ω, w_ζ); the
    swing-ankle position p_Sw(t) (3) [m] and the swing speed bound v̄_Sw [m/s] of the reach row.

    Args:
        horizon: H ≥ 1.
        strategy: Which keyframe quantities are free.
        gravity: g [m/s²].
        solver: ``"ipopt"`` or ``"sqpmethod"`` (with ``qrqp``).

    Returns:
        The NLP (:class:`ReplanNLP`), built once per arguments.
    """
    free_x, free_v, surface_cost = _FREE[strategy]
    h = horizon
    p = ca.SX.sym("p", _n_params(h))
    t0, x0, y0, xd0, yd0 = (p[i] for i in range(5))
    foot0 = p[5:8]
    plane0 = p[8:11]
    orig = [p[11 + 7 * i: 18 + 7 * i] for i in range(h + 1)]
    base = 11 + 7 * (h + 1)
    zeta_nom, y_line, side0 = p[base], p[base + 1], p[base + 2]
    wx, wv, ww, wz = (p[base + 3 + i] for i in range(4))
    swing_now, swing_speed = p[base + 7:base + 10], p[base + 10]
    names, w_vars = [], []

    def var(name: str) -> ca.SX:
        v = ca.SX.sym(name)
        names.append(name)
        w_vars.append(v)
        return v

    xf = [foot0[0]]
    zf = [foot0[2]]
    w0 = ca.sqrt(gravity / pipm.apex_height()(plane0, foot0))
    va = [ca.sqrt(xd0**2 - w0**2 * (x0 - foot0[0]) ** 2)]
    om = [w0]
    planes = [plane0]
    for i in range(1, h + 1):
        o = orig[i - 1]
        xf.append(var(f"x_foot_{i}") if free_x else o[0])
        zf.append(o[1])
        va.append(var(f"apex_velocity_{i}") if free_v else o[2])
        planes.append(ca.vertcat(var(f"a_{i}"), o[4], var(f"c_{i}")))
        om.append(var(f"omega_{i}"))
    r = orig[h]
    xf.append(r[0])
    zf.append(r[1])
    va.append(r[2])
    planes.append(r[3:6])
    om.append(r[6])
    phi = keyframe_map()
    g_eq, g_in, lb_in, ub_in = [], [], [], []
    xs, ts, dur = [], [], []
    for j in range(h + 1):
        out = phi(va[j], xf[j], om[j], om[j + 1], xf[j + 1], va[j + 1])
        xs.append(out[2])
        ts.append(out[4])
        dur.append(out[5])
        length = xf[j + 1] - xf[j]
        # Switch strictly between the feet: both roots of Φ's quadratic well defined.
        g_in += [out[2] - xf[j], xf[j + 1] - out[2]]
        lb_in += [_MARGIN, _MARGIN]
        ub_in += [ca.inf, ca.inf]
        g_in.append(va[j] ** 2 + om[j] ** 2 * length**2 - va[j + 1] ** 2)
        lb_in.append(1e-6)
        ub_in.append(ca.inf)
    g_in.append(xs[0] - x0)
    lb_in.append(_MARGIN)
    ub_in.append(ca.inf)
    durations = [pipm.travel_time()(x0, xd0, xs[0], om[0], xf[0])]
    for j in range(1, h + 1):
        durations.append(dur[j - 1] - ts[j - 1] + ts[j])
    # Lateral: step 0 from the measured state about its fixed foot, then synchronized feet.
    ch, sh = ca.cosh(om[0] * durations[0]), ca.sinh(om[0] * durations[0])
    y_sw = [foot0[1] + (y0 - foot0[1]) * ch + yd0 / om[0] * sh]
    yd = w0 * (y0 - foot0[1]) * sh + yd0 * ch
    yk, yf, widths, side = y_sw[0], [foot0[1]], [], side0
    for j in range(1, h + 1):
        yfj, yd = lateral_placement()(yk, yd, durations[j], om[j], y_line)
        side = -side
        widths.append(side * (yfj - yf[-1]))
        yf.append(yfj)
        yk = y_line
        y_sw.append(y_line)
    for j in range(1, h + 1):
        g_eq.append(om[j] ** 2 * pipm.apex_height()(planes[j], ca.vertcat(xf[j], yf[j], zf[j]))
                    - gravity)
    for j in range(h + 1):
        gap = planes[j] - planes[j + 1]
        g_eq.append(gap[0] * xs[j] + gap[1] * y_sw[j] + gap[2])
    lengths = [xf[j + 1] - xf[j] for j in range(h + 1)] if free_x else []
    zeta = t0 + durations[0]
    # Swing reach (module docstring): the last switch-placement row.
    reach = (swing_speed * (zeta - t0)) ** 2 - ca.sumsqr(ca.vertcat(xf[1], yf[1], zf[1])
                                                         - swing_now)
    g_in.append(reach)
    lb_in.append(0.0)
    ub_in.append(ca.inf)
    cost = wz * (zeta - zeta_nom) ** 2
    for i in range(1, h + 1):
        o = orig[i - 1]
        cost += wx * (xf[i] - o[0]) ** 2 + wv * (va[i] - o[2]) ** 2
        cost += (ww if surface_cost else _FOLLOW * ww) * (om[i] - o[6]) ** 2
    w = ca.vertcat(*w_vars)
    g = ca.vertcat(*g_eq, *g_in, *lengths, *widths)
    nlp = {"x": w, "p": p, "f": cost, "g": g}
    if solver == "ipopt":
        opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                "ipopt.tol": 1e-11, "ipopt.constr_viol_tol": 1e-11, "ipopt.max_iter": 200,
                "ipopt.warm_start_init_point": "yes", "ipopt.warm_start_bound_push": 1e-9,
                "ipopt.warm_start_mult_bound_push": 1e-9, "ipopt.mu_init": 1e-4}
    else:
        opts = {"qpsol": "qrqp", "print_time": False, "print_header": False,
                "print_iteration": False, "print_status": False,
                "qpsol_options": {"print_iter": False, "print_header": False,
                                  "print_info": False, "error_on_fail": False},
                "tol_pr": 1e-11, "tol_du": 1e-9, "max_iter": 100, "error_on_fail": False}
    # Trial points off the feasible region can make an orbital energy negative (NaN square
    # roots); the line search rejects them, so CasADi's warning about each one is noise.
    opts["show_eval_warnings"] = False
    nlp_solver = ca.nlpsol(f"replan_h{h}_{strategy.value}", solver, nlp, opts)
    reader = ca.Function("replan_outputs", [w, p],
                         [ca.vertcat(*xf[1:h + 1]), ca.vertcat(*va[1:h + 1]),
                          ca.vertcat(*om[1:h + 1]), ca.horzcat(*planes[1:h + 1]).T, zeta,
                          ca.vertcat(*lengths) if lengths else ca.DM.zeros(0, 1),
                          ca.vertcat(*widths)],
                         ["w", "p"], ["x_foot", "apex_velocity", "omega", "planes",
                                      "landing_instant", "step_length", "step_width"])
    return ReplanNLP(nlp_solver, reader, tuple(names), len(g_eq), len(lengths), len(widths),
                     tuple(float(v) for v in ca.evalf(ca.vertcat(*lb_in)).full().ravel()),
                     tuple(float(v) for v in ca.evalf(ca.vertcat(*ub_in)).full().ravel()),
                     len(g_eq) + len(g_in) - 1,
                     nlp_certificate(nlp, f"replan_kkt_h{h}_{strategy.value}"))


_WARM: dict[tuple[object, ...], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}


def _solve(nlp: ca.Function, args: dict[str, object], built: ReplanNLP, replacement: bool,
           solver_name: str) -> tuple[dict[str, ca.DM], bool, str]:
    """One NLP solve: (solution, success, status); evaluation errors become a failure."""
    try:
        sol = nlp(**args)
    except RuntimeError as e:  # e.g. a generated twin whose evaluation fails
        return {}, False, f"exception: {' '.join(str(e).split())[:200]}"
    if replacement and "success" not in nlp.stats() and built.certificate is not None:
        success, status = certify(built.certificate, sol, args, dual_tol=1e-7)
        return sol, success, status
    stats = nlp.stats()
    return sol, bool(stats.get("success", False)), str(stats.get("return_status", "unknown"))


def replan(nominal: Plan, planner: Planner, replanning: Replanning, t: float,
           state: np.ndarray | tuple[float, ...], *, step: int | None = None,
           weights: ReplanWeights | None = None, solver: str | ca.Function = "ipopt",
           warm_start: bool = True, swing_foot: np.ndarray | None = None) -> ReplanResult:
    r"""Re-plan the next H keyframes from a measured CoM state (module docstring).

    Args:
        nominal: The plan in effect (its keyframes are the ones to rejoin).
        planner: Planner settings (g, m, walking line).
        replanning: Strategy, horizon H and bounds.
        t: Time of the measured state [s].
        state: Measured CoM (x, y, z, ẋ, ẏ, ż) [m, m/s].
        step: Current step index k (default: the step of ``nominal`` at time t).
        weights: Cost weights (default :class:`ReplanWeights`).
        solver: ``"ipopt"`` (default) or ``"sqpmethod"``; or a solver Function with the
            signature of ``replan_solver(H, strategy, g, "sqpmethod").solver`` (e.g. its
            generated twin), accepted by the KKT certificate.
        warm_start: Start from the last solution of the same NLP when there is one.
        swing_foot: Current swing-ankle position p_Sw(t) [m] (3): enables the swing-reach
            constraint with ``replanning.swing_speed_max`` or the nominal swing's speed if
            that is more (module docstring); None leaves
            foot k+1 and the landing instant to the cost alone.

    Raises:
        ProblemError: Strategy NONE, or a horizon that reaches past the plan's landing target.
        ReplanError: The NLP failed or is infeasible (its status attached), or its solution
            does not make a valid plan; the caller keeps the previous plan.
    """
    strategy, h = replanning.strategy, replanning.horizon
    if strategy is ReplanStrategy.NONE:
        raise ProblemError("replanning.strategy", strategy.value, "is 'none': re-planning is off")
    wts = weights or ReplanWeights()
    j = (step - nominal.steps[0].index) if step is not None else \
        nominal.steps.index(nominal.step_at(t))
    n = len(nominal.steps)
    if j + h + 1 > n:
        raise ProblemError("replanning.horizon", h, f"must be <= {n - 1 - j}: step "
                           f"{nominal.steps[j].index} leaves {n - 1 - j} keyframes before the "
                           "landing target to rejoin")
    s = [float(v) for v in state]
    cur = nominal.steps[j]
    records = list(nominal.steps) + [None]
    surfaces = [r.surface if r else nominal.next_surface for r in records]
    omegas = [r.omega if r else nominal.next_omega for r in records]
    kf = nominal.keyframes
    p = [t, s[0], s[1], s[3], s[4], *cur.foot, *cur.surface]
    for i in range(j + 1, j + h + 2):
        p += [kf.foot_x[i], kf.terrain_height[i], kf.apex_velocity[i], *surfaces[i], omegas[i]]
    p += [cur.t_end, nominal.y_line, 1.0 if cur.stance is Stance.LEFT else -1.0,
          wts.foot_x, wts.apex_velocity, wts.omega, wts.landing_instant]
    reach_on = swing_foot is not None
    speed = replanning.swing_speed_max
    if reach_on and cur.t_end > t and j + 1 < n:  # the nominal swing is always within reach
        nominal_need = float(np.linalg.norm(np.asarray(nominal.steps[j + 1].foot, float)
                                            - np.asarray(swing_foot, float))) / (cur.t_end - t)
        speed = max(speed, nominal_need)
    p += [*(np.asarray(swing_foot, float) if reach_on else cur.foot), speed]
    replacement = isinstance(solver, ca.Function)
    built = replan_solver(h, strategy, planner.gravity, "sqpmethod" if replacement else solver)
    nlp, reader = (solver if replacement else built.solver), built.outputs
    solver_name = solver.name() if replacement else solver
    key = (h, strategy, planner.gravity, solver_name, id(solver) if replacement else 0)
    r = replanning
    lbg = np.r_[np.zeros(built.n_equalities), built.lbg_switch,
                np.full(built.n_lengths, r.step_length_min),
                np.full(built.n_widths, r.step_width_min)]
    if not reach_on:
        lbg[built.reach_row] = -np.inf
    ubg = np.r_[np.zeros(built.n_equalities), built.ubg_switch,
                np.full(built.n_lengths, r.step_length_max),
                np.full(built.n_widths, r.step_width_max)]
    guess, lbx, ubx = [], [], []
    for name in built.variables:
        kind, i = name.rsplit("_", 1)
        q = j + int(i)
        value, lo, hi = {
            "x_foot": (kf.foot_x[q], -np.inf, np.inf),
            "apex_velocity": (kf.apex_velocity[q], r.apex_velocity_min, r.apex_velocity_max),
            "a": (surfaces[q][0], -np.inf, np.inf), "c": (surfaces[q][2], -np.inf, np.inf),
            "omega": (omegas[q], r.omega_min, r.omega_max)}[kind]
        guess.append(value)
        lbx.append(lo)
        ubx.append(hi)
    args: dict[str, object] = {"x0": guess, "p": p, "lbx": lbx, "ubx": ubx, "lbg": lbg,
                               "ubg": ubg}
    cold = dict(args)
    warm = warm_start and key in _WARM
    if warm:
        args["x0"], args["lam_x0"], args["lam_g0"] = _WARM[key]
    start = time.perf_counter()
    sol, success, status = _solve(nlp, args, built, replacement, solver_name)
    if not success and warm:
        # The stored start belongs to another state (or run): try once from the keyframes.
        _WARM.pop(key, None)
        sol, success, status = _solve(nlp, cold, built, replacement, solver_name)
    elapsed = time.perf_counter() - start
    if not success:
        _WARM.pop(key, None)
        raise ReplanError(solver_name, status, f"{h}-step {strategy.value} re-plan from step "
                          f"{cur.index} at t = {t:.4f} s (x = {s[0]:.4f} m, ẋ = {s[3]:.4f} m/s)")
    _WARM[key] = (np.asarray(sol["x"]).ravel(), np.asarray(sol["lam_x"]).ravel(),
                  np.asarray(sol["lam_g"]).ravel())
    out = reader(sol["x"], p)
    x_new = np.asarray(out[0]).ravel()
    v_new = np.asarray(out[1]).ravel()
    planes = np.asarray(out[3]).reshape(h, 3)
    m = len(kf.foot_x)
    foot_x, apex, surf = list(kf.foot_x), list(kf.apex_velocity), list(surfaces)
    for i in range(h):
        foot_x[j + 1 + i], apex[j + 1 + i] = float(x_new[i]), float(v_new[i])
        surf[j + 1 + i] = tuple(float(c) for c in planes[i])
    new_kf = Keyframes(tuple(foot_x[j:]), kf.terrain_height[j:], tuple(apex[j:]),
                       kf.com_height[j:], tuple(tuple(c) for c in surf[j:m]))
    try:
        new_plan = _plan_from_state(planner, new_kf, s, t, first_index=cur.index,
                                    first_stance=cur.stance, first_foot_y=cur.foot[1])
    except PlanningError as e:
        raise ReplanError(solver_name, "plan_rejected", str(e)) from None
    new_plan = replace(new_plan, y_line=nominal.y_line)
    _log.info("re-plan %s H=%d from step %d: cost %.4g, %s in %.2f ms", strategy.value, h,
              cur.index, float(sol["f"]), status, 1e3 * elapsed)
    return ReplanResult(new_plan, new_kf, strategy, h, float(sol["f"]), status,
                        int(nlp.stats().get("iter_count", 0)), elapsed)


def pushed_state(plan: Plan, push: Push) -> tuple[float, np.ndarray]:
    """The plan's CoM state where the push acts (x = at_x, or t = at_time), plus Δv.

    Args:
        plan: The nominal plan.
        push: The disturbance.

    Returns:
        The push time [s] and the pushed state (x, y, z, ẋ, ẏ, ż) [m, m/s].

    Raises:
        PlanningError: If at_x or at_time lies outside the plan.
    """
    if push.at_time is not None:
        t = float(push.at_time)
        if not plan.t_start <= t < plan.t_end:
            raise PlanningError(f"push.at_time = {t:g} s is outside the plan "
                                f"[{plan.t_start:g}, {plan.t_end:g}) s")
    else:
        x_end = plan.steps[-1].switch_state[0]
        x_start = plan.steps[0].start_state[0]
        if not x_start <= float(push.at_x) < x_end:
            raise PlanningError(f"push.at_x = {push.at_x:g} m is outside the plan "
                                f"[{x_start:g}, {x_end:g}) m")
        t = float(brentq(lambda tt: plan.com_at(tt)[0][0] - push.at_x, plan.t_start,
                         plan.t_end, xtol=1e-14))
    p, v, _ = plan.com_at(t)
    return t, np.r_[p, v + np.asarray(push.delta_velocity, float)]
