r"""Re-planning after a disturbance (Section 4.2): solving the H-step NLP and building the plan.

The NLP itself (variables, constraints, cost, its parameters by name) is
:mod:`phasewalk.planner.replan_nlp`. :class:`ReplanSolver` owns one built NLP (H, strategy,
solver) and its warm start: built once before a control loop starts, each
:meth:`~ReplanSolver.solve` starts from its own last solution. It also takes a solver
Function of the NLP's signature (e.g. the generated twin of the ``sqpmethod`` solver); that
output, which carries no statistics, is accepted by the KKT certificate :attr:`~phasewalk.planner.replan_nlp.ReplanNLP.certificate`.
:func:`solve_replan` is one cold re-plan.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy.optimize import brentq

from phasewalk.buffered import BufferedFunction, call_named_once
from phasewalk.exceptions import PlanningError, ProblemError, ReplanError
from phasewalk.kkt import certify
from phasewalk.planner.keyframes import Keyframes, Plan
from phasewalk.planner.keyframes import plan_from_state as _plan_from_state
from phasewalk.planner.replan_nlp import pack_parameters, replan_solver
from phasewalk.planner.state_space_planner import algorithm1
from phasewalk.problem import Planner, Push, Replanning, ReplanStrategy, Stance

__all__ = ["ReplanResult", "ReplanSolver", "ReplanWeights", "pushed_state", "solve_replan"]

_log = logging.getLogger(__name__)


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


def _solve(nlp: ca.Function, args: dict[str, object], certificate: BufferedFunction | None,
           cert_args: dict[str, object] | None = None, buffered: bool = False
           ) -> tuple[dict[str, ca.DM | np.ndarray], bool, str, dict[str, object]]:
    """One NLP solve: (solution, success, status, statistics); evaluation errors become a
    failure. ``certificate``: a replacement solver's KKT certificate (None: the solver's own
    status), evaluated on ``cert_args`` (the same values as ``args``; default ``args``).
    ``buffered``: evaluate through a buffer made for the call (``args`` flat arrays; the
    solution's entries flat arrays; :func:`~phasewalk.buffered.call_named_once`)."""
    try:
        sol = call_named_once(nlp, args) if buffered else nlp(**args)  # type: ignore[arg-type]
    except RuntimeError as e:  # e.g. a generated twin whose evaluation fails
        return {}, False, f"exception: {' '.join(str(e).split())[:200]}", {}
    # a buffered call sets up no statistics (and a generated twin carries none)
    stats: dict[str, object] = {} if buffered else nlp.stats()
    if certificate is not None and "success" not in stats:
        success, status = certify(certificate, sol, args if cert_args is None else cert_args,
                                  dual_tol=1e-7)
        return sol, success, status, stats
    return (sol, bool(stats.get("success", False)), str(stats.get("return_status", "unknown")),
            stats)


class ReplanSolver:
    """One re-planning NLP (H, strategy, solver) and the warm start it owns.

    Built once (before a control loop starts); :meth:`solve` re-plans and keeps the solution
    as the start of the next solve of this object.

    Args:
        horizon: H ≥ 1.
        strategy: The strategy (not NONE).
        gravity: g [m/s²].
        solver: ``"ipopt"`` (default) or ``"sqpmethod"``; or a solver Function with the
            signature of ``replan_solver(H, strategy, g, "sqpmethod").solver`` (e.g. its
            generated twin), whose output is accepted by the NLP's KKT certificate.

    Raises:
        ProblemError: Strategy NONE.
    """

    __slots__ = ("_algorithm1", "_bounds", "_certificate", "_kinds", "_outputs", "_warm", "built",
                 "horizon", "nlp", "replacement", "solver_name", "strategy")

    def __init__(self, horizon: int, strategy: ReplanStrategy, gravity: float,
                 solver: str | ca.Function = "ipopt") -> None:
        if strategy is ReplanStrategy.NONE:
            raise ProblemError("replanning.strategy", strategy.value,
                               "is 'none': re-planning is off")
        if strategy is ReplanStrategy.AUTO:
            raise ProblemError("replanning.strategy", strategy.value,
                               "is chosen by the run-time supervisor; give one of keyframe, "
                               "com_surface, switching_instant, combined")
        self.horizon, self.strategy = horizon, strategy
        self.replacement = isinstance(solver, ca.Function)
        self.built = replan_solver(horizon, strategy, gravity,
                                   "sqpmethod" if self.replacement else str(solver))
        self.nlp: ca.Function = solver if self.replacement else self.built.solver
        self.solver_name = solver.name() if self.replacement else str(solver)
        # the last x, lam_x, lam_g (DM from IPOPT, flat arrays from a replacement solver)
        self._warm: tuple[ca.DM | np.ndarray, ...] | None = None
        # Each variable's kind and keyframe (x_foot_1 -> ("x_foot", 1)), and the bounds of the
        # last solve (by the Replanning bounds they come from and the reach row's state), as
        # DM for the solver and as arrays for the certificate: the same values every re-plan
        # of one setting, converted once (~0.1 ms of conversion per re-plan otherwise).
        self._kinds = [(kind, int(i)) for kind, i in
                       (name.rsplit("_", 1) for name in self.built.variables)]
        self._bounds: tuple[tuple[object, ...], dict[str, ca.DM], dict[str, np.ndarray]] \
            | None = None
        # The certificate and the outputs reader through preallocated buffers (their plain
        # calls cost ~0.1 ms of argument conversion per re-plan); the solver as usual
        # (IPOPT's statistics, a generated twin's one work memory: phasewalk.buffered).
        cert = self.built.certificate
        self._certificate = BufferedFunction(cert) if self.replacement and cert is not None \
            else None
        self._outputs = BufferedFunction(self.built.outputs)
        self._algorithm1: dict[int, BufferedFunction] = {}  # by keyframe count M

    @property
    def has_warm_start(self) -> bool:
        """Whether the next :meth:`solve` starts from this object's last solution."""
        return self._warm is not None

    def forget(self) -> None:
        """Drop the stored warm start: the next :meth:`solve` starts from the keyframes (e.g.
        after a warm-up solve before a control loop)."""
        self._warm = None

    def solve(self, nominal: Plan, planner: Planner, replanning: Replanning, t: float,
              state: np.ndarray | tuple[float, ...], *, step: int | None = None,
              weights: ReplanWeights | None = None, warm_start: bool = True,
              swing_foot: np.ndarray | None = None) -> ReplanResult:
        r"""Re-plan the next H keyframes from a measured CoM state (module docstring).

        Args:
            nominal: The plan in effect (its keyframes are the ones to rejoin).
            planner: Planner settings (g, m, walking line).
            replanning: Bounds (its strategy and horizon must be this solver's).
            t: Time of the measured state [s].
            state: Measured CoM (x, y, z, ẋ, ẏ, ż) [m, m/s].
            step: Current step index k (default: the step of ``nominal`` at time t).
            weights: Cost weights (default :class:`ReplanWeights`).
            warm_start: Start from this object's last solution when there is one.
            swing_foot: Current swing-ankle position p_Sw(t) [m] (3): enables the swing-reach
                constraint with ``replanning.swing_speed_max`` or the nominal swing's speed if
                that is more (module docstring); None leaves foot k+1 and the landing
                instant to the cost alone.

        Raises:
            ProblemError: Settings of another strategy or horizon, or a horizon that reaches
                past the plan's landing target.
            ReplanError: The NLP failed or is infeasible (its status attached), or its
                solution does not make a valid plan; the caller keeps the previous plan.
        """
        h, r = self.horizon, replanning
        if (r.strategy, r.horizon) != (self.strategy, h):
            raise ProblemError("replanning", f"{r.strategy.value}, H = {r.horizon}",
                               f"must be this solver's {self.strategy.value}, H = {h}")
        j = (step - nominal.steps[0].index) if step is not None else \
            nominal.steps.index(nominal.step_at(t))
        n = len(nominal.steps)
        if j + h + 1 > n:
            raise ProblemError("replanning.horizon", h, f"must be <= {n - 1 - j}: step "
                               f"{nominal.steps[j].index} leaves {n - 1 - j} keyframes before "
                               "the landing target to rejoin")
        s = [float(v) for v in state]
        p, surfaces, omegas = _parameters(nominal, r, weights or ReplanWeights(), j, t, s,
                                          swing_foot, h)
        bounds, cert_bounds = self._bounds_of(r, swing_foot is not None)
        # A replacement (generated) solver is called through a one-call buffer with arrays
        # (its solution arrays too); IPOPT as usual, with DM (its statistics).
        buffered = self.replacement
        x0 = np.array(self._guess(nominal, j, surfaces, omegas), float)
        args: dict[str, object] = {"x0": x0 if buffered else ca.DM(x0),
                                   "p": p if buffered else ca.DM(p),
                                   **(cert_bounds if buffered else bounds)}
        cold = dict(args)
        cert_args = {"p": p, **cert_bounds}
        warm = warm_start and self._warm is not None
        if warm and self._warm is not None:
            args["x0"], args["lam_x0"], args["lam_g0"] = self._warm
        cur = nominal.steps[j]
        start = time.perf_counter()
        sol, success, status, stats = _solve(self.nlp, args, self._certificate, cert_args,
                                             buffered)
        if not success and warm:
            # The stored start belongs to another state (or run): try once from the keyframes.
            self._warm = None
            sol, success, status, stats = _solve(self.nlp, cold, self._certificate, cert_args,
                                                 buffered)
        elapsed = time.perf_counter() - start
        if not success:
            self._warm = None
            raise ReplanError(self.solver_name, status, f"{h}-step {self.strategy.value} "
                              f"re-plan from step {cur.index} at t = {t:.4f} s (x = "
                              f"{s[0]:.4f} m, ẋ = {s[3]:.4f} m/s)")
        self._warm = (sol["x"], sol["lam_x"], sol["lam_g"])
        m = len(nominal.keyframes.foot_x) - j
        if m not in self._algorithm1:
            self._algorithm1[m] = BufferedFunction(algorithm1(m))
        new_plan, new_kf = _new_plan(nominal, planner, self._outputs(sol["x"], p), j, h,
                                     s, t, surfaces, self.solver_name, self._algorithm1[m])
        cost = float(np.asarray(sol["f"]).ravel()[0])
        _log.info("re-plan %s H=%d from step %d: cost %.4g, %s in %.2f ms", self.strategy.value,
                  h, cur.index, cost, status, 1e3 * elapsed)
        return ReplanResult(new_plan, new_kf, self.strategy, h, cost, status,
                            int(stats.get("iter_count", 0)), elapsed)

    def _guess(self, nominal: Plan, j: int, surfaces: list[tuple[float, float, float]],
               omegas: list[float]) -> list[float]:
        """x0 of one solve: the keyframes' values of the variables."""
        kf, out = nominal.keyframes, []
        for kind, i in self._kinds:
            q = j + i
            out.append(kf.foot_x[q] if kind == "x_foot" else
                       kf.apex_velocity[q] if kind == "apex_velocity" else
                       surfaces[q][0] if kind == "a" else surfaces[q][2] if kind == "c" else
                       omegas[q])
        return out

    def _bounds_of(self, r: Replanning, reach_on: bool
                   ) -> tuple[dict[str, ca.DM], dict[str, np.ndarray]]:
        """lbx, ubx, lbg, ubg of one solve (as DM, and as arrays), kept while the bounds of
        ``r`` and the reach row's state stay those of the last solve."""
        key = (r, reach_on)  # the whole (frozen) settings: no bound can be left out of it
        if self._bounds is None or self._bounds[0] != key:
            a = self._arguments(r, reach_on)
            arrays = {k: np.asarray(a[k], float) for k in ("lbx", "ubx", "lbg", "ubg")}
            self._bounds = (key, {k: ca.DM(v) for k, v in arrays.items()}, arrays)
        return self._bounds[1], self._bounds[2]

    def _arguments(self, r: Replanning, reach_on: bool) -> dict[str, object]:
        """The bounds of one solve (those of ``r``; the reach row off without ``reach_on``)."""
        built = self.built
        lbg = np.r_[np.zeros(built.n_equalities), built.lbg_switch,
                    np.full(built.n_lengths, r.step_length_min),
                    np.full(built.n_widths, r.step_width_min)]
        if not reach_on:
            lbg[built.reach_row] = -np.inf
        ubg = np.r_[np.zeros(built.n_equalities), built.ubg_switch,
                    np.full(built.n_lengths, r.step_length_max),
                    np.full(built.n_widths, r.step_width_max)]
        lbx, ubx = [], []
        for kind, _ in self._kinds:
            lo, hi = {"x_foot": (-np.inf, np.inf),
                      "apex_velocity": (r.apex_velocity_min, r.apex_velocity_max),
                      "a": (-np.inf, np.inf), "c": (-np.inf, np.inf),
                      "omega": (r.omega_min, r.omega_max)}[kind]
            lbx.append(lo)
            ubx.append(hi)
        return {"lbx": lbx, "ubx": ubx, "lbg": lbg, "ubg": ubg}


def _parameters(nominal: Plan, r: Replanning, wts: ReplanWeights, j: int, t: float,
                s: list[float], swing_foot: np.ndarray | None, h: int
                ) -> tuple[np.ndarray, list[tuple[float, float, float]], list[float]]:
    """The packed p of a re-plan from step position j, and every keyframe's plane and ω."""
    cur = nominal.steps[j]
    records = list(nominal.steps) + [None]
    surfaces = [rec.surface if rec else nominal.next_surface for rec in records]
    omegas = [rec.omega if rec else nominal.next_omega for rec in records]
    kf = nominal.keyframes
    values: dict[str, object] = {
        "time": t, "com_x": s[0], "com_y": s[1], "com_xd": s[3], "com_yd": s[4],
        "foot": cur.foot, "plane": cur.surface, "landing_instant": cur.t_end,
        "y_line": nominal.y_line, "side": 1.0 if cur.stance is Stance.LEFT else -1.0,
        "weights": (wts.foot_x, wts.apex_velocity, wts.omega, wts.landing_instant)}
    for i in range(1, h + 2):
        q = j + i
        values[f"keyframe_{i}"] = (kf.foot_x[q], kf.terrain_height[q], kf.apex_velocity[q],
                                   *surfaces[q], omegas[q])
    speed = r.swing_speed_max
    if swing_foot is not None and cur.t_end > t and j + 1 < len(nominal.steps):
        # the nominal swing is always within reach
        need = float(np.linalg.norm(np.asarray(nominal.steps[j + 1].foot, float)
                                    - np.asarray(swing_foot, float))) / (cur.t_end - t)
        speed = max(speed, need)
    values["swing_foot"] = cur.foot if swing_foot is None else swing_foot
    values["swing_speed"] = speed
    return pack_parameters(h, values), surfaces, omegas


def _new_plan(nominal: Plan, planner: Planner, out: list[np.ndarray], j: int, h: int,
              s: list[float], t: float, surfaces: list[tuple[float, float, float]],
              solver_name: str, call: BufferedFunction | None = None
              ) -> tuple[Plan, Keyframes]:
    """The plan (Algorithm 1 from the state, through ``call`` when given) of the
    re-designed keyframes."""
    kf, cur = nominal.keyframes, nominal.steps[j]
    x_new, v_new = out[0], out[1]
    planes = out[3].reshape((h, 3), order="F")  # the H × 3 output, column-major
    foot_x, apex, surf = list(kf.foot_x), list(kf.apex_velocity), list(surfaces)
    for i in range(h):
        foot_x[j + 1 + i], apex[j + 1 + i] = float(x_new[i]), float(v_new[i])
        surf[j + 1 + i] = tuple(float(c) for c in planes[i])
    m = len(kf.foot_x)
    new_kf = Keyframes(tuple(foot_x[j:]), kf.terrain_height[j:], tuple(apex[j:]),
                       kf.com_height[j:], tuple(tuple(c) for c in surf[j:m]))
    try:
        new_plan = _plan_from_state(planner, new_kf, s, t, first_index=cur.index,
                                    first_stance=cur.stance, first_foot_y=cur.foot[1],
                                    call=call, y_line=nominal.y_line)
    except PlanningError as e:
        raise ReplanError(solver_name, "plan_rejected", str(e)) from None
    return new_plan, new_kf


def solve_replan(nominal: Plan, planner: Planner, replanning: Replanning, t: float,
                 state: np.ndarray | tuple[float, ...], *, step: int | None = None,
                 weights: ReplanWeights | None = None, solver: str | ca.Function = "ipopt",
                 swing_foot: np.ndarray | None = None) -> ReplanResult:
    """One cold re-plan (a fresh :class:`ReplanSolver` of ``replanning``'s strategy and H).

    For repeated re-plans with warm starts keep a :class:`ReplanSolver`. Arguments and errors
    as :meth:`ReplanSolver.solve`; ``solver`` as :class:`ReplanSolver`.
    """
    rs = ReplanSolver(replanning.horizon, replanning.strategy, planner.gravity, solver)
    return rs.solve(nominal, planner, replanning, t, state, step=step, weights=weights,
                    swing_foot=swing_foot)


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
