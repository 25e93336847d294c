r"""Algorithm 2 as one smooth, callback-free CasADi NLP per stance.

For step k (stance s, landing foot s.other at ζ_k) the decision variables are the pre-impact
swing-ankle velocity v_td = ṗ_Sw,k(ζ_k⁻) (3) and the heights of the free swing control points
(3, see :mod:`phasewalk.trajectory.curves`). With p_k(ζ_k) = (p_CoM,k(ζ_k⁻) − δ, 0,
p_foot,k+1) and ṗ_k(ζ_k) = (ṗ_CoM,k(ζ_k⁻), 0, v_td) (the hip at the planned CoM less the
robot's CoM offset δ, see :mod:`phasewalk.trajectory.nominal`; the trunk is upright and still
after t_p):

    θ⁻, θ̇⁻ = r⁻¹(p_k(ζ_k), ṗ_k(ζ_k))                (analytic IK of ``model``)
    θ̇⁺, Λ  = Δ_f(θ⁻, θ̇⁻)                              (Eq. 11, landing foot s.other)
    (ṽ_H, ṽ_Tr, ṽ_Sw) = J_r^{s.other}(θ⁻) θ̇⁺            (constraint (i), new stance's outputs)

    min  ‖ṽ_H − ṗ_CoM,k+1(ζ_k)‖² + ε ‖D P_z‖²
    s.t. |ṽ_Sw| ≤ max_swing_velocity, −ϵ ≤ ṽ_Sw,z,  |ṽ_Tr| ≤ max_trunk_rate    (ii)
         v_td,z ≤ −min_touchdown_speed                 (guard: the ankle lands moving down)
         v_td,x² + v_td,y² ≤ σ² v_td,z²                  (landing slope, σ = max_touchdown_slope)
         S(s_a, s_b) P_z ≥ max terrain + clearance     (clearance on the window [s_a, s_b])
         d_min² ≤ ‖p_Sw(s_j) − hip joint(s_j)‖² ≤ d_max²  (swing leg reach at ``REACH_PHASES``)
         z_Sw(s_j) ≥ h_j                                  (sole clearance at ``SOLE_PHASES``)
         v_td,z ≥ −max_touchdown_speed                   (a soft landing a real foot takes)

Sole clearance. The sole is level with its bottom face at the ankle point, so its box clears
the ground if the ankle is above the highest terrain under [x − R, x + R], R = L/2 + 5 mm (L the
sole length, ``SOLE_REACH_MARGIN``), by the margin c w(s) (c = ``sole_clearance``, w ramping
from 0 at lift-off and touchdown to 1 over the first and last ``SOLE_RAMP`` of the swing). The
NLP takes those required heights h_j at the 24 phases ``SOLE_PHASES`` (every 0.04) as the
parameter ``sole_heights``, so its rows z_Sw(s_j) ≥ h_j are linear; the caller
(:mod:`phasewalk.trajectory.nominal`) computes h_j from the exact step ground at the swing's
x(s_j), which depends on v_td,x only, and re-solves until the h_j of the solution's own x are
the ones it was solved with. Each sample's R also grows by the ankle's travel to its
neighbouring samples, which covers the ground between samples (measured: 19 fixed-R phases
let a heel clip a 0.1 m drop's edge by 10 mm between samples; 49 phases made the rows so
nearly dependent that the generated SQP stalled; a fixed 30 mm made the last 0.1 m drop so
late that the hip was 3 cm off at the last landing).

Constraints (iii)-(v) hold by construction of the curves. ε ‖D P_z‖² (second differences of
the swing heights, ε = ``SHAPE_WEIGHT``) only fixes the otherwise free shape; the residual
reported is ‖ṽ_H − ṗ_CoM,k+1(ζ_k)‖ alone. The lower bound on ṽ_Sw,z keeps the next step's
swing from starting into the ground; ϵ = ``LIFT_OFF_TOLERANCE`` (1 mm/s, a dip of well under a
micrometre before the swing curve turns up) because the exact bound 0 can be infeasible
together with the landing slope (measured: −2.7e-4 m/s was the best a re-planned step
reached). The landing-slope row bounds where the foot lands when it
reaches the ground a little early or late: a swing-height error δz at touchdown moves the
contact point by about σ δz along the ground, so a grazing touchdown (σ ≫ 1) turns a
millimetre of height error into centimetres of foothold error.

The NLP is built once per robot and stance; :attr:`Algorithm2.problem` is the ``nlpsol``
problem dict so another plugin (``sqpmethod`` + ``qrqp``, fatrop) can be swapped in, and
:meth:`Algorithm2.with_solver` (or ``algorithm2(..., solver=<Function>)``) takes any solver
Function of the same signature, e.g. a generated twin (``casadi.external``). Such a solver
reports no statistics; its solutions are accepted by a KKT certificate
(:func:`phasewalk.codegen.certify`).
"""

from __future__ import annotations

import dataclasses
import enum
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, TypeAlias, cast

import casadi as ca
import numpy as np

from phasewalk.buffered import BufferedFunction
from phasewalk.kkt import certify, nlp_certificate
from phasewalk.exceptions import ProblemError, TrajectoryError
from phasewalk.problem import Stance, Trajectory

from phasewalk.model import KNEE, Biped, BipedFrame
from phasewalk.model.ik import leg_geometry
from phasewalk.trajectory.bezier_polynomials import bezier
from phasewalk.trajectory.curves import (
    CLEARANCE_WINDOW,
    SWING_ADVANCE,
    SWING_DEGREE,
    clearance_matrix_symbolic,
    smoothness_matrix,
    swing_control_points,
)

__all__ = ["KNEE_MARGIN", "LIFT_OFF_TOLERANCE", "PARAMETERS", "REACH_PHASES", "SHAPE_WEIGHT",
           "SOLE_PHASES", "SOLE_RAMP", "SOLE_REACH_MARGIN",
           "Algorithm2", "SolverChoice", "StepSolution", "Touchdown", "algorithm2",
           "default_options", "replan_ipopt_options", "sole_subset_problem"]

SolverChoice: TypeAlias = "str | ca.Function | Mapping[Stance, ca.Function | Algorithm2]"
"""An ``nlpsol`` plugin name, a solver Function (e.g. a generated twin), or one per stance;
per stance also a prepared :class:`Algorithm2` (what a control loop's supervisor holds, so a
re-plan pairs nothing)."""

LIFT_OFF_TOLERANCE = 1e-3
"""ϵ: how fast the lifting (old stance) ankle may move down right after the impact [m/s]."""

SHAPE_WEIGHT = 1e-6
"""ε of the swing-shape regularization [1/s²·(m/s)²/m² ~ dimensionless weight]."""

REACH_PHASES = (0.2, 0.35, 0.5, 0.65, 0.8)
"""Phases s at which the swing ankle is kept within the swing leg's reach."""
KNEE_MARGIN = 0.1
"""Margin from the knee limits (straight, fully bent) for the reach constraint [rad]."""
SOLE_PHASES = tuple(float(s) for s in np.linspace(0.04, 0.96, 24))
"""Phases s at which the sole's box is kept clear of the terrain profile."""
SOLE_RAMP = 0.2
"""Fraction of the swing at each end over which the sole's clearance margin ramps up [-]."""
SOLE_REACH_MARGIN = 0.005
"""How far beyond the sole's toe and heel the terrain profile is dilated [m]."""
_NO_TERRAIN = {"sole_heights": np.full(len(SOLE_PHASES), -1e3), "swing_advance": SWING_ADVANCE}

PARAMETERS: tuple[tuple[str, int], ...] = (
    ("com_position", 3), ("com_velocity", 3), ("next_com_velocity", 3), ("stance_ankle", 3),
    ("landing", 3), ("lift_off", 3), ("lift_off_velocity", 3), ("duration", 1),
    ("clear_height", 1), ("hip_samples", 3 * len(REACH_PHASES)), ("clearance_window", 2),
    ("touchdown_slope", 1), ("swing_advance", 3), ("sole_heights", len(SOLE_PHASES)),
)
"""Names and sizes of the NLP parameter vector p, in order: the hip's pre-impact position
p_CoM,k(ζ_k⁻) − δ [m] (δ = ``NominalTrajectory.com_offset``), ṗ_CoM,k(ζ_k⁻) [m/s],
ṗ_CoM,k+1(ζ_k) [m/s], stance ankle p_foot,k [m], p_foot,k+1 [m],
lift-off ankle [m], ṽ_Sw,k−1 [m/s], T [s], max terrain height + clearance [m], the
nominal hip p_CoM,k − δ at the phases ``REACH_PHASES`` [m] (3 each), the clearance window
(s_a, s_b) in phase [-] (default ``CLEARANCE_WINDOW``), the landing slope bound σ [-]
(``Trajectory.max_touchdown_slope``), the horizontal fractions of the swing's P_2, P_3, P_4
between P_1 and P_5 [-] (default ``SWING_ADVANCE``, see :mod:`phasewalk.trajectory.curves`;
last but one), the heights h_j the ankle must keep at ``SOLE_PHASES``
for the sole to clear the ground [m] (default −1000: no ground; last)."""

_N_X = 6
_STATIONARITY_TOL = 1e-8  # [∇f units] KKT certificate of a replacement solver's output


@dataclass(frozen=True, slots=True)
class StepSolution:
    """One solve of Algorithm 2.

    Attributes:
        touchdown_velocity: Pre-impact swing velocity ṗ_Sw,k(ζ_k⁻) [m/s].
        heights: Heights of the free swing control points [m].
        residual: ‖ṽ_H,k − ṗ_CoM,k+1(ζ_k)‖ [m/s].
        post_velocity: (ṽ_H, ṽ_Tr, ṽ_Sw) [m/s, rad/s, m/s] (9).
        impulse: Ground impulse Λ on the landing ankle [N·s] (3).
        q: θ⁻ = θ⁺ [m, rad] (12).
        v_minus: θ̇⁻ [m/s, rad/s] (12).
        v_plus: θ̇⁺ (12).
        status: Solver return status.
        iterations: Solver iterations.
    """

    touchdown_velocity: np.ndarray
    heights: np.ndarray
    residual: float
    post_velocity: np.ndarray
    impulse: np.ndarray
    q: np.ndarray
    v_minus: np.ndarray
    v_plus: np.ndarray
    status: str
    iterations: int


class Touchdown(enum.Enum):
    """How the touchdown velocity is chosen."""

    OPTIMAL = "optimal"
    """Algorithm 2: minimize the post-impact hip-velocity mismatch."""
    NAIVE = "naive"
    """Baseline: zero horizontal velocity, the minimum downward speed."""


@dataclass(frozen=True, slots=True, eq=False)
class Algorithm2:
    """The Algorithm 2 NLP of one stance, built once, solved per step.

    Attributes:
        stance: Stance foot of the steps it solves (the landing foot is ``stance.other``).
        problem: The ``nlpsol`` problem dict {x, p, f, g} (SX: the impact's KKT system is
            solved symbolically, so the NLP is one flat expression graph).
        evaluate: Function ``algorithm2_eval_<stance>``: inputs ``x`` (6), ``p``; outputs
            ``residual`` [m/s], ``post_velocity`` (9), ``impulse`` (3), ``q`` (12),
            ``v_minus`` (12), ``v_plus`` (12).
        solver: The ``nlpsol`` Function (IPOPT unless another plugin was given), or a
            replacement of the same signature (:meth:`with_solver`).
        solver_name: Its plugin name (the Function's name for a replacement).
        certificate: KKT residuals (:func:`phasewalk.codegen.nlp_certificate`) that accept a
            replacement solver's output, which carries no statistics; None for ``nlpsol``.
    """

    stance: Stance
    problem: dict[str, ca.SX] = field(repr=False)
    evaluate: ca.Function = field(repr=False)
    solver: ca.Function = field(repr=False)
    solver_name: str
    certificate: ca.Function | None = field(default=None, repr=False)
    calls: _Buffered | None = field(default=None, repr=False, compare=False)
    """The evaluation and the certificate through preallocated buffers (built here if None;
    shared by the copies :meth:`with_solver` makes)."""

    def __post_init__(self) -> None:
        # The evaluation and the certificate of every solve through preallocated buffers
        # (phasewalk.buffered): ~0.15 ms less per re-planned step. The solver is called as
        # usual: an nlpsol's statistics, a generated twin's one work memory.
        if self.calls is None:
            object.__setattr__(self, "calls", _Buffered(BufferedFunction(self.evaluate),
                                                        _buffered(self.certificate)))

    def with_solver(self, solver: ca.Function, certificate: ca.Function | None = None,
                    buffered: BufferedFunction | None = None) -> Algorithm2:
        """The same NLP solved by another Function with ``nlpsol``'s signature (e.g. the
        generated twin of an ``sqpmethod`` solver loaded with ``casadi.external``);
        ``certificate``: this NLP's KKT certificate if already built (else built here), and
        ``buffered`` its buffered call if already built.

        Raises:
            TrajectoryError: If its inputs or outputs do not match this NLP's.
        """
        want = {"x0": self.problem["x"].shape, "p": self.problem["p"].shape,
                "lbg": self.problem["g"].shape, "x": self.problem["x"].shape,
                "lam_g": self.problem["g"].shape}
        have = {n: solver.size_in(n) for n in ("x0", "p", "lbg") if n in solver.name_in()}
        have |= {n: solver.size_out(n) for n in ("x", "lam_g") if n in solver.name_out()}
        if have != want:
            raise TrajectoryError(solver.name(), "incompatible",
                                  f"{self.stance.value} stance: solver sizes {have} do not "
                                  f"match the Algorithm 2 NLP's {want}")
        if certificate is None:
            certificate = nlp_certificate(self.problem, f"algorithm2_kkt_{self.stance.value}")
        assert self.calls is not None
        calls = _Buffered(self.calls.evaluate, buffered if buffered is not None and
                          buffered.function is certificate else _buffered(certificate))
        return dataclasses.replace(self, solver=solver, solver_name=solver.name(),
                                   certificate=certificate, calls=calls)

    @staticmethod
    def parameters(**values: Any) -> np.ndarray:
        """Pack named parameters (see :data:`PARAMETERS`) into the vector p
        (``clearance_window`` defaults to ``CLEARANCE_WINDOW``)."""
        values = {"clearance_window": CLEARANCE_WINDOW, **_NO_TERRAIN, **values}
        parts = []
        for name, size in PARAMETERS:
            if name not in values:
                raise ProblemError(f"Algorithm2.parameters {name}", None,
                                   f"must be given ({size} entries)")
            v = np.atleast_1d(np.asarray(values[name], dtype=float)).ravel()
            if v.size != size:
                raise ProblemError(f"Algorithm2.parameters {name}", v.tolist(),
                                   f"must have {size} entries")
            parts.append(v)
        return np.concatenate(parts)

    @staticmethod
    def bounds(settings: Trajectory) -> dict[str, np.ndarray]:
        """lbx, ubx, lbg, ubg for the settings (speeds are bounds, not baked in)."""
        vmax, wmax = settings.max_swing_velocity, settings.max_trunk_rate
        down = min(vmax, settings.max_touchdown_speed)
        lbx = np.array([-vmax, -vmax, -down, -np.inf, -np.inf, -np.inf])
        ubx = np.array([vmax, vmax, -settings.min_touchdown_speed, np.inf, np.inf, np.inf])
        n_hull = SWING_DEGREE + 1
        n_reach = len(REACH_PHASES)
        n_sole = len(SOLE_PHASES)
        lbg = np.r_[-vmax, -vmax, -LIFT_OFF_TOLERANCE, -wmax, -wmax, -wmax, np.zeros(n_hull),
                    np.zeros(n_reach), -np.inf, np.zeros(n_sole)]
        ubg = np.r_[vmax, vmax, vmax, wmax, wmax, wmax, np.full(n_hull, np.inf),
                    np.ones(n_reach), 0.0, np.full(n_sole, np.inf)]
        return {"lbx": lbx, "ubx": ubx, "lbg": lbg, "ubg": ubg}

    def solve(self, p: np.ndarray, settings: Trajectory, x0: np.ndarray, *,
              touchdown: Touchdown = Touchdown.OPTIMAL, step: int = 0,
              lam_x0: np.ndarray | None = None, lam_g0: np.ndarray | None = None
              ) -> tuple[StepSolution, dict[str, np.ndarray]]:
        """Solve for one step, warm-started from x0 (and multipliers when given).

        ``settings`` gives the bounds (speeds, trunk rates); the landing slope σ is an entry of
        the parameter vector ``p`` (``touchdown_slope``), fixed when ``p`` was packed.

        Returns:
            The solution and the raw solver output (x, lam_x, lam_g) for the next warm start.

        Raises:
            TrajectoryError: If the solver does not succeed (status attached, step named).
        """
        b = self.bounds(settings)
        if touchdown is Touchdown.NAIVE:
            fixed = np.array([0.0, 0.0, -settings.min_touchdown_speed])
            b["lbx"][:3] = b["ubx"][:3] = fixed
            x0 = np.r_[fixed, x0[3:]]
        args: dict[str, Any] = {"x0": x0, "p": p, **b}
        if lam_x0 is not None:
            args["lam_x0"] = lam_x0
        if lam_g0 is not None:
            args["lam_g0"] = lam_g0
        out, success, status = self._run(args, step)
        if not success:
            # An SQP can stall ("search direction too small") on a hard swing (a foot that must
            # clear a riser just ahead of its toe): restarting from where it stopped, without
            # its multipliers, measured to reach IPOPT's optimum (to 7e-11 m/s).
            restart = {k: v for k, v in args.items() if k not in ("x0", "lam_x0", "lam_g0")}
            out, success, status = self._run({**restart, "x0": np.array(out["x"]).ravel()},
                                             step)
        if not success:
            raise TrajectoryError(self.solver_name, status, _diagnose(step, out, b))
        x = np.array(out["x"]).ravel()
        sol = self._solution(x, p, status, int(self.solver.stats().get("iter_count", -1)))
        raw = {k: np.array(out[k]).ravel() for k in ("x", "lam_x", "lam_g")}
        return sol, raw

    def _run(self, args: dict[str, Any], step: int) -> tuple[dict[str, Any], bool, str]:
        """One call of the solver: its output, whether it succeeded and its status."""
        try:
            out = self.solver(**args)
        except RuntimeError as e:  # e.g. a generated twin whose evaluation fails
            raise TrajectoryError(self.solver_name, "exception",
                                  f"step {step}: {' '.join(str(e).split())[:200]}") from None
        stats = self.solver.stats()
        if self.certificate is not None and "success" not in stats:
            # Stationarity to 1e-8: the generated sqpmethod runs at tol_du 1e-10, and a point
            # it stalled at (its own status would say so) must not pass for an optimum.
            assert self.calls is not None
            success, status = certify(self.calls.certificate or self.certificate, out, args,
                                      dual_tol=_STATIONARITY_TOL, complementarity_tol=1e-6)
        else:
            success, status = bool(stats.get("success", False)), \
                str(stats.get("return_status", "unknown"))
        return out, success, status

    def _solution(self, x: np.ndarray, p: np.ndarray, status: str, iters: int) -> StepSolution:
        assert self.calls is not None
        res, post, imp, q, vm, vp = self.calls.evaluate(x, p)
        return StepSolution(x[:3].copy(), x[3:].copy(), float(res[0]), post, imp, q, vm, vp,
                            status, iters)

    def at(self, x: np.ndarray, p: np.ndarray) -> StepSolution:
        """Evaluate (no solve) at a given x = (touchdown velocity, heights)."""
        return self._solution(np.asarray(x, dtype=float), p, "evaluated", 0)


def _buffered(certificate: ca.Function | None) -> BufferedFunction | None:
    """The buffered call of a certificate (None for none, or one that is generated code)."""
    if certificate is None or certificate.class_name() == "External":
        return None
    return BufferedFunction(certificate)


@dataclass(frozen=True, slots=True)
class _Buffered:
    """The buffered calls of an :class:`Algorithm2` (the certificate: a replacement
    solver's, unless it is generated code itself)."""

    evaluate: BufferedFunction
    certificate: BufferedFunction | None


def _diagnose(step: int, out: dict[str, Any], b: dict[str, np.ndarray]) -> str:
    """Name the step and the violated quantity of a failed solve."""
    g = np.array(out["g"]).ravel()
    names = (["post-impact swing velocity " + c for c in "xyz"]
             + ["post-impact trunk rate " + c for c in ("roll", "pitch", "yaw")]
             + [f"swing clearance control point {i} (m above the required height)"
                for i in range(SWING_DEGREE + 1)]
             + [f"swing leg reach at s = {s} (0 = fully bent, 1 = straight knee)"
                for s in REACH_PHASES]
             + ["landing slope (horizontal² − σ² vertical² touchdown speed) [m²/s²]"]
             + [f"sole clearance at s = {s:.2f} (m above the terrain profile)"
                for s in SOLE_PHASES])
    worst, what = 0.0, "no constraint violated (solver did not converge)"
    for name, val, lo, hi in zip(names, g, b["lbg"], b["ubg"], strict=True):
        viol = max(lo - val, val - hi, 0.0)
        if viol > worst:
            worst, what = viol, f"{name} = {val:.4g} outside [{lo:.4g}, {hi:.4g}]"
    return f"step {step}: Algorithm 2 infeasible or unsolved; worst violation: {what}"


def _reach(biped: Biped, side: Stance, ctrl: ca.SX, hips: ca.SX) -> ca.SX:
    """(‖p_Sw − hip joint‖² − d_min²)/(d_max² − d_min²) at the reach phases (trunk upright)."""
    geo = leg_geometry(biped, side)
    knee = (0 if side is Stance.LEFT else 3) + KNEE
    lo, hi = biped.joint_lower[knee], biped.joint_upper[knee]

    def dist2(angle: float) -> float:
        return geo.thigh**2 + geo.shank**2 + 2 * geo.thigh * geo.shank * np.cos(angle)

    d_min2, d_max2 = dist2(hi - KNEE_MARGIN), dist2(lo + KNEE_MARGIN)
    rows = []
    for j, s in enumerate(REACH_PHASES):
        joint = hips[3 * j:3 * j + 3] + ca.DM(geo.hip_offset)
        rows.append((ca.sumsqr(bezier(ctrl, s) - joint) - d_min2) / (d_max2 - d_min2))
    return ca.vertcat(*rows)


def _sole_rows(ctrl: ca.SX, named: dict[str, ca.SX]) -> ca.SX:
    """z_Sw(s_j) − h_j at ``SOLE_PHASES`` (module docstring) [m]."""
    heights = named["sole_heights"]
    return ca.vertcat(*[bezier(ctrl, s)[2] - heights[j] for j, s in enumerate(SOLE_PHASES)])


def _impact(biped: Biped, landing: Stance, q: ca.SX, v_minus: ca.SX) -> tuple[ca.SX, ca.SX]:
    """Δ_f of Eq. 11 as SX, the KKT system of ``Biped.impact_map`` solved symbolically (one
    flat expression graph instead of a linsol node: ~3× faster Hessians in IPOPT)."""
    _, _, jac, _ = biped.frame_kinematics(BipedFrame.ankle(landing))(q, v_minus)
    m = biped.mass_matrix()(q)
    kkt = ca.vertcat(ca.horzcat(m, -jac[:3, :].T), ca.horzcat(jac[:3, :], ca.SX.zeros(3, 3)))
    sol = ca.solve(kkt, ca.vertcat(m @ v_minus, ca.SX.zeros(3)))
    return sol[:12], sol[12:]


def _build(biped: Biped, stance: Stance, solver: str, options: dict[str, Any]) -> Algorithm2:
    landing = stance.other
    x = ca.SX.sym("x", _N_X)
    p = ca.SX.sym("p", sum(n for _, n in PARAMETERS))
    named, i = {}, 0
    for name, size in PARAMETERS:
        named[name] = p[i:i + size]
        i += size
    v_td, heights = x[:3], x[3:]
    p_out = ca.vertcat(named["com_position"], ca.SX.zeros(3), named["landing"])
    pd_out = ca.vertcat(named["com_velocity"], ca.SX.zeros(3), v_td)
    q, v_minus = biped.inverse_kinematics(stance)(p_out, pd_out, named["stance_ankle"])
    v_plus, impulse = _impact(biped, landing, q, v_minus)
    _, j_new, _ = biped.output_map(landing)(q, v_plus)
    post = j_new @ v_plus
    err = post[0:3] - named["next_com_velocity"]
    ctrl = swing_control_points(named["lift_off"], named["lift_off_velocity"], named["landing"],
                                v_td, heights, named["duration"], named["swing_advance"])
    z = ctrl[2, :].T
    window = named["clearance_window"]
    hull = clearance_matrix_symbolic(window[0], window[1]) @ z - named["clear_height"]
    shape = ca.DM(smoothness_matrix()) @ z
    f = ca.sumsqr(err) + SHAPE_WEIGHT * ca.sumsqr(shape)
    slope = ca.sumsqr(v_td[:2]) - named["touchdown_slope"] ** 2 * v_td[2] ** 2
    g = ca.vertcat(post[6:9], post[3:6], hull, _reach(biped, landing, ctrl, named["hip_samples"]),
                   slope, _sole_rows(ctrl, named))
    problem = {"x": x, "p": p, "f": f, "g": g}
    evaluate = ca.Function(f"algorithm2_eval_{stance.value}", [x, p],
                           [ca.norm_2(err), post, impulse, q, v_minus, v_plus],
                           ["x", "p"], ["residual", "post_velocity", "impulse", "q", "v_minus",
                                        "v_plus"])
    nlp = ca.nlpsol(f"algorithm2_{stance.value}", solver, problem, options)
    return Algorithm2(stance, problem, evaluate, nlp, solver)


def default_options(solver: str) -> dict[str, Any]:
    """Quiet options for IPOPT (and an exact-Hessian SQP with qrqp for ``sqpmethod``)."""
    if solver == "ipopt":
        return {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                "ipopt.tol": 1e-12, "ipopt.acceptable_tol": 1e-10,
                "ipopt.bound_relax_factor": 0.0}
    if solver == "sqpmethod":
        # error_on_fail False: a QP qrqp cannot finish (measured on a drop's swing) lets the
        # SQP go on from its iterate instead of raising; success is still the SQP's own
        return {"qpsol": "qrqp", "print_time": False, "print_header": False,
                "print_iteration": False, "print_status": False, "qpsol_options": {"print_iter": False,
                                                            "print_header": False,
                                                            "error_on_fail": False}}
    return {"print_time": False}


def sole_subset_problem(problem: Mapping[str, ca.SX], k: int) -> dict[str, ca.SX]:
    """The NLP with only k of its sole-clearance rows, chosen by a parameter.

    g keeps every row before the sole rows and replaces the ``len(SOLE_PHASES)`` sole rows by
    S (z_Sw(s_j) − h_j)_j, S a k × ``len(SOLE_PHASES)`` selection matrix (one 1 per row)
    appended to p (column-major): the QP sub-problems of an SQP then have k instead of 24
    sole rows (the 6 × 43 problem's QR is dense, 49 × 49). A point this NLP solves is a
    solution of the full NLP when it passes the full NLP's KKT certificate with the
    dropped rows' multipliers zero (the sole rows are linear in x, so a row that holds with a
    zero multiplier changes neither stationarity nor feasibility).

    Args:
        problem: The Algorithm 2 problem dict (:attr:`Algorithm2.problem`).
        k: Number of sole rows kept.

    Returns:
        The problem dict {x, p, f, g}; bounds of its rows: those of the full problem's rows
        before the sole rows, then 0 ≤ row (k).
    """
    g, n = problem["g"], len(SOLE_PHASES)
    head = g.numel() - n
    select = ca.SX.sym("sole_rows", k, n)
    return {"x": problem["x"], "p": ca.vertcat(problem["p"], ca.vec(select)),
            "f": problem["f"], "g": ca.vertcat(g[:head], select @ g[head:])}


def replan_ipopt_options() -> dict[str, Any]:
    """IPOPT options for a re-plan's Algorithm 2 solves started at the old solution: the
    defaults with the adaptive barrier update (the default monotone update starts at
    μ = 0.1, far from a start that is nearly optimal), its probing (Mehrotra) oracle and
    IPOPT's warm start of the primal point (``warm_start_init_point``: the start moved into
    the bounds' interior by 1e-5 only, the bound multipliers started at 1e-5, instead of
    the default push of 1e-2 and unit multipliers; with it the adaptive update's first μ
    comes from the oracle: μ₀ = 1e-1 and 1e-5 gave the same iterations on five pushes'
    solves of the re-planned step and the next);
    and MUMPS without its permuting scaling (``mumps_permuting_scaling`` 0: the weighted
    matching it computes for every factorization of the 92-row KKT system was ~0.4 ms of a
    2.5 ms solve; the same iterations, iterates within 9e-13 on the bench's 80 solves).

    Measured on the re-plan bench's 32 solves of the re-planned step and the next
    (session 7, compiled callbacks, thread CPU): 9.5 and 8 iterations (median; 18 at most)
    against 13.5 and 8 with the adaptive update from 1e-4 and its quality-function oracle
    (whose section search was ~60 % of IPOPT's time per iteration) and 29.5 and 21 with the
    defaults; both solves 4.9–5.3 ms with the permuting scaling against 6.5–7.0 ms with the
    options before, 4.4–4.5 ms without it (at load 1–7); the rest of the horizon's 48 solves
    13 against 14.5 iterations. Every solution passes the KKT certificate of a generated
    solver (stationarity 1e-8); touchdown velocities within 7.3e-9 m/s of the default's, the
    free swing heights within 2e-4 m (their cost weight is ``SHAPE_WEIGHT`` = 1e-6: a height
    moved by 2e-4 m changes the cost by ~4e-14, below IPOPT's ``tol`` of 1e-12, so either
    solution is an optimum to that tolerance). ``tests/test_chain.py`` checks both against
    the KKT certificate and each other.
    """
    return {**default_options("ipopt"), "ipopt.mu_strategy": "adaptive",
            "ipopt.mu_oracle": "probing", "ipopt.mu_init": 1e-4,
            "ipopt.warm_start_init_point": "yes", "ipopt.warm_start_bound_push": 1e-5,
            "ipopt.warm_start_mult_bound_push": 1e-5, "ipopt.mumps_permuting_scaling": 0}


def algorithm2(biped: Biped, stance: Stance, solver: SolverChoice = "ipopt",
               options: dict[str, Any] | None = None) -> Algorithm2:
    """The Algorithm 2 NLP of a robot and stance, built once and kept on the robot
    (``Biped.cached``); a replacement solver reuses the robot's NLP and KKT certificate, so
    pairing it is cheap.

    Args:
        biped: The robot.
        stance: Stance foot of the step (the landing foot is ``stance.other``).
        solver: ``nlpsol`` plugin name; or a solver Function of the same signature (e.g. a
            generated twin, see :meth:`Algorithm2.with_solver`), or a mapping from stance to
            such Functions or to prepared :class:`Algorithm2` objects, returned as they are
            (``options`` is then ignored).
        options: Solver options; None for :func:`default_options`.
    """
    if isinstance(solver, Mapping):
        solver = solver[stance]
    if isinstance(solver, Algorithm2):
        if solver.stance is not stance:
            raise TrajectoryError(solver.solver_name, "incompatible",
                                  f"an Algorithm 2 of the {solver.stance.value} stance given "
                                  f"for the {stance.value} stance")
        return solver
    if isinstance(solver, ca.Function):
        base = algorithm2(biped, stance)
        cert = biped.cached(f"algorithm2_kkt_{stance.value}",
                            lambda: nlp_certificate(base.problem,
                                                    f"algorithm2_kkt_{stance.value}"))
        buf = cast(BufferedFunction, biped.cached(
            f"algorithm2_kkt_{stance.value}_buffered",
            lambda: cast(ca.Function, BufferedFunction(cert))))
        return base.with_solver(solver, cert, buf)
    opts = default_options(solver) if options is None else options
    key = f"algorithm2_{stance.value}_{solver}_{sorted(opts.items())!r}"
    return cast(Algorithm2, biped.cached(key, lambda: _build(biped, stance, solver, opts)))
