"""The summary table of a walk: steps, landing errors, tracking errors, torques, re-plans."""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from phasewalk.control.certificate import StabilityReport
from phasewalk.model.layout import BipedFrame
from phasewalk.problem import Stance
from phasewalk.sim.certify import certify_run
from phasewalk.sim.result import EventKind
from phasewalk.sim.walk import Walk
from phasewalk.trajectory.residual import a2_residuals

__all__ = ["GROUPS", "LOADED", "StepLanding", "Summary", "centre_of_pressure", "summarize"]

LOADED = 0.1
"""Fraction of the robot's weight both normal forces carry at the ticks whose CoPs are compared."""
GROUPS = (("hip", slice(0, 3), "m"), ("trunk", slice(3, 6), "rad"), ("swing", slice(6, 9), "m"))
"""Output groups of Eq. 20: name, rows of y, unit."""


@dataclass(frozen=True, slots=True)
class StepLanding:
    """One touchdown.

    Attributes:
        step: Step index k that ended.
        time: Actual touchdown instant T_k [s].
        time_error: T_k − ζ_k [s].
        foothold_error: Distance of the landed ankle from the planned foothold [m].
    """

    step: int
    time: float
    time_error: float
    foothold_error: float


@dataclass(frozen=True, slots=True)
class Summary:
    """Figures of one walk.

    Attributes:
        name: Problem name.
        completed: Whether every planned step was taken.
        reason: Failure reason (empty on success).
        end_time: When the run ended [s].
        steps_planned: Number of planned steps N.
        landings: Each touchdown.
        rms: RMS of ‖y‖ per output group over the whole run (hip, trunk, swing).
        rms_settled: The same after the first touchdown.
        final: ‖y‖ per output group at the last tick.
        max_joint_torque: Largest |τ| of the hip and knee joints [N·m].
        max_ankle_torque: Largest |τ_ankle| component [N·m].
        replans: Number of re-plans that took effect, and of failed ones (failed, declined
            or dropped).
        replan_latency: Largest latency used (detection → references in effect, simulated)
            [s] (NaN without re-plans).
        tick_median: Median controller time per tick [s].
        tick_max: Largest controller time per tick [s].
        real_time_factor: Simulated over wall-clock time [-].
        latency_model: ``fixed`` or ``measured`` (``replanning.latency_model``).
        latency: The fixed latency [s] (``replanning.latency``).
        replan_events: Per re-plan: (detection time [s], step, latency used [s], wall time
            to the first references [s], wall time of the rest [s], applied).
        judge_events: Per judged jump (the plan in effect predicted at a detection inside R,
            on the re-planning path, not in the supervisor's per-tick times): (detection time
            [s], step, wall time [s], thread CPU time [s], doomed).
        tick_p99: 99th percentile of the controller time per tick [s].
        supervisor_p50: Median supervisor time per tick (re-plan computation excluded) [s].
        supervisor_p99: Its 99th percentile [s].
        supervisor_max: Its largest [s].
        replans_declined: Re-plans declined by the adoption check.
        a2_residuals: Algorithm 2's (A2) residual ‖ṽ_H,k − ṗ_CoM,k+1(ζ_k)‖ per step of the
            walk's nominal trajectory, before any re-plan (:mod:`phasewalk.trajectory.residual`)
            [m/s].
        engine: Physics engine of the run.
        sole_outside: Ticks at which the controller's commanded (τ_ankle, f) asks for more
            than the true sole can produce (a centre of pressure off the sole, yaw beyond the
            wrench cone, slip or pull), and the number of ticks.
        sole_excess: Worst excess beyond the sole: CoP x [m], CoP y [m], yaw [N·m] (0 where
            never outside).
        torque_saturated: Ticks with a hip or knee torque at its limit (within 0.1 %).
        cop_gap: The measured centre of pressure (the engine's ground wrench,
            ``SimResult.ground_moment``) against the commanded one (τ_ankle and the QP's f):
            RMS of the difference in x and y, and its largest norm [m], over the ticks where
            both normal forces carry at least ``LOADED`` of the robot's weight (0 under the
            ideal foot, which passes τ_ankle to the ground; NaN without such ticks).
        cop_at_edge: Ticks at which the measured centre of pressure is within 1 mm of the
            true sole's edge or beyond it.
        stability: The run's stability certificate (Eq. 19 on its impacts, with a verdict;
            ``stability.as_dict()`` gives the scalars to log), or None when not computed.
    """

    name: str
    completed: bool
    reason: str
    end_time: float
    steps_planned: int
    landings: tuple[StepLanding, ...]
    rms: tuple[float, float, float]
    rms_settled: tuple[float, float, float]
    final: tuple[float, float, float]
    max_joint_torque: float
    max_ankle_torque: float
    replans: tuple[int, int]
    replan_latency: float
    tick_median: float
    tick_max: float
    real_time_factor: float
    latency_model: str = "fixed"
    latency: float = 0.0
    replan_events: tuple[tuple[float, int, float, float, float, bool], ...] = ()
    judge_events: tuple[tuple[float, int, float, float, bool], ...] = ()
    tick_p99: float = float("nan")
    supervisor_p50: float = float("nan")
    supervisor_p99: float = float("nan")
    supervisor_max: float = float("nan")
    replans_declined: int = 0
    a2_residuals: tuple[float, ...] = ()
    engine: str = "pinocchio"
    sole_outside: tuple[int, int] = (0, 0)
    sole_excess: tuple[float, float, float] = (0.0, 0.0, 0.0)
    torque_saturated: int = 0
    cop_gap: tuple[float, float, float] = (float("nan"),) * 3
    cop_at_edge: int = 0
    stability: StabilityReport | None = None

    def table(self) -> str:
        """A plain-text table for the terminal."""
        outcome = "completed" if self.completed else f"FAILED at {self.end_time:.3f} s: " \
                                                     f"{self.reason}"
        lines = [f"{self.name}: {outcome}",
                 f"steps taken {len(self.landings)} / {self.steps_planned}",
                 f"{'step':>4} {'T_k [s]':>9} {'T_k - ζ_k [ms]':>15} {'foothold err [mm]':>18}"]
        for s in self.landings:
            lines.append(f"{s.step:>4d} {s.time:>9.4f} {1e3 * s.time_error:>15.2f} "
                         f"{1e3 * s.foothold_error:>18.2f}")
        lines.append(f"{'output':<6} {'RMS':>10} {'RMS after T_1':>14} {'final':>10}")
        for (name, _, unit), a, b, c in zip(GROUPS, self.rms, self.rms_settled, self.final,
                                            strict=True):
            lines.append(f"{name:<6} {a:>10.4g} {b:>14.4g} {c:>10.4g}  [{unit}]")
        lines.append(f"max torque: joints {self.max_joint_torque:.1f} N·m, ankle "
                     f"{self.max_ankle_torque:.1f} N·m")
        out, n = self.sole_outside
        ex = self.sole_excess
        lines.append(f"sole: commanded CoP/ankle torques outside the sole on {out} of {n} ticks "
                     f"({100.0 * out / max(n, 1):.1f} %); worst excess CoP x "
                     f"{1e3 * ex[0]:.1f} mm, CoP y {1e3 * ex[1]:.1f} mm, yaw {ex[2]:.2f} N·m")
        gx, gy, gmax = self.cop_gap
        lines.append(f"CoP measured vs commanded: RMS x {1e3 * gx:.1f} mm, y {1e3 * gy:.1f} mm, "
                     f"worst {1e3 * gmax:.1f} mm; measured CoP at the sole's edge (within 1 mm) "
                     f"on {self.cop_at_edge} ticks")
        lines.append(f"joint torque saturation: {self.torque_saturated} ticks "
                     f"({100.0 * self.torque_saturated / max(n, 1):.1f} %); engine {self.engine}")
        lat = "-" if np.isnan(self.replan_latency) else f"{1e3 * self.replan_latency:.2f} ms"
        model = (f"fixed {1e3 * self.latency:.1f} ms" if self.latency_model == "fixed"
                 else "measured wall time")
        lines.append(f"re-plans: {self.replans[0]} (failed {self.replans[1]}, of which declined "
                     f"{self.replans_declined}), latency model {model}, largest latency {lat}")
        for t, k, used, w1, w2, applied in self.replan_events:
            lines.append(f"  detected {t:.4f} s in step {k}: latency {1e3 * used:.2f} ms, wall "
                         f"{1e3 * w1:.2f} ms to the first references + {1e3 * w2:.2f} ms for "
                         f"the rest{'' if applied else ' (dropped: the step ended first)'}")
        for t, k, wall, cpu, doomed in self.judge_events:
            lines.append(f"  judged {t:.4f} s in step {k} (inside R): the plan in effect "
                         f"predicted in {1e3 * wall:.2f} ms wall, {1e3 * cpu:.2f} ms CPU, "
                         f"{'doomed: re-planned' if doomed else 'not doomed'}")
        lines.append(f"controller tick: median {1e6 * self.tick_median:.1f} µs, p99 "
                     f"{1e6 * self.tick_p99:.1f} µs, max {1e6 * self.tick_max:.1f} µs; "
                     f"supervisor: median {1e6 * self.supervisor_p50:.1f} µs, p99 "
                     f"{1e6 * self.supervisor_p99:.1f} µs, max {1e6 * self.supervisor_max:.1f} µs; "
                     f"real-time factor {self.real_time_factor:.2f} (simulated s per "
                     f"wall-clock s: {'faster' if self.real_time_factor > 1 else 'slower'} "
                     "than real time)")
        if self.a2_residuals:
            lines.append("(A2) residual per step [m/s]: "
                         + " ".join(f"{r:.4f}" for r in self.a2_residuals))
        if self.stability is not None:
            lines.append(self.stability.table())
        return "\n".join(lines)


def _norms(y: np.ndarray) -> np.ndarray:
    return np.stack([np.linalg.norm(y[:, sl], axis=1) for _, sl, _ in GROUPS], axis=1)


def summarize(walk: Walk, stability: bool = True) -> Summary:
    """The figures of a walk (see :class:`Summary`).

    Args:
        walk: The run.
        stability: Whether to evaluate the stability certificate (:func:`certify_run`,
            about 40 reset-map evaluations per impact).
    """
    r = walk.result
    feet = {s.index + 1: np.asarray(s2.foot) for s, s2 in zip(walk.plan.steps,
                                                               walk.plan.steps[1:], strict=False)}
    feet[walk.plan.steps[-1].index + 1] = np.asarray(walk.plan.next_foot)
    events = [e for e in r.events if e.kind is EventKind.REPLAN]
    for rp in walk.replans:  # footholds of the plan in effect when the step ended
        for s, s2 in zip(rp.plan.steps, (*rp.plan.steps[1:], None), strict=True):
            feet[s.index + 1] = np.asarray(s2.foot if s2 is not None else rp.plan.next_foot)
    landings = []
    ankle = {side: walk.biped.frame_kinematics(BipedFrame.ankle(side)) for side in Stance}
    for e in r.events_of(EventKind.TOUCHDOWN):
        # The simulator starts a control tick at each touchdown instant, in the new stance;
        # after the last touchdown there is none, so use the landing (swing) foot just before.
        i = min(int(np.searchsorted(r.t, e.time)), len(r.t) - 1)
        if abs(r.t[i] - e.time) < 1e-12:
            side = Stance.LEFT if r.stance[i] == 0 else Stance.RIGHT
        else:
            i = max(int(np.searchsorted(r.t, e.time)) - 1, 0)
            side = (Stance.LEFT if r.stance[i] == 0 else Stance.RIGHT).other
        pos = np.asarray(ankle[side](ca.DM(r.q[i]), ca.DM(r.v[i]))[0]).ravel()
        err = float(np.linalg.norm(pos - feet[e.step + 1])) if e.step + 1 in feet else np.nan
        landings.append(StepLanding(e.step, e.time, e.data.get("time_error", np.nan), err))
    n = _norms(r.y) if len(r.t) else np.zeros((1, 3))
    t1 = landings[0].time if landings else np.inf
    settled = n[r.t > t1] if np.any(r.t > t1) else n[-1:]
    failed = len(r.events_of(EventKind.REPLAN_FAILED))
    declined = sum(1 for e in r.events_of(EventKind.REPLAN_FAILED)
                   if e.data.get("declined", 0.0) == 1.0)
    sup = np.asarray(walk.supervisor_time, float)

    def pct(x: np.ndarray, q: float) -> float:
        return float(np.percentile(x, q)) if len(x) else float("nan")
    return Summary(
        name=walk.problem.name, completed=r.outcome.completed, reason=r.outcome.reason,
        end_time=float(r.outcome.time), steps_planned=len(walk.plan.steps),
        landings=tuple(landings),
        rms=tuple(float(v) for v in np.sqrt(np.mean(n**2, axis=0))),
        rms_settled=tuple(float(v) for v in np.sqrt(np.mean(settled**2, axis=0))),
        final=tuple(float(v) for v in n[-1]),
        max_joint_torque=float(np.abs(r.tau[:, :6]).max()) if len(r.t) else 0.0,
        max_ankle_torque=float(np.abs(r.tau[:, 6:]).max()) if len(r.t) else 0.0,
        replans=(len(events), failed),
        replan_latency=max((e.data.get("latency", np.nan) for e in events), default=np.nan),
        tick_median=float(np.median(r.solve_time)) if len(r.t) else np.nan,
        tick_max=float(np.max(r.solve_time)) if len(r.t) else np.nan,
        real_time_factor=r.real_time_factor,
        latency_model=walk.latency_model.value, latency=walk.latency,
        replan_events=tuple((float(x.time), x.step, x.latency, x.wall_first, x.wall_rest,
                             x.applied) for x in walk.replans),
        judge_events=tuple((float(j.time), j.step, j.wall, j.cpu, j.doomed)
                           for j in walk.judges),
        tick_p99=pct(np.asarray(r.solve_time), 99.0), supervisor_p50=pct(sup, 50.0),
        supervisor_p99=pct(sup, 99.0), supervisor_max=float(sup.max()) if len(sup) else np.nan,
        replans_declined=declined, engine=r.engine, **_sole_report(walk),
        a2_residuals=tuple(a.norm for a in a2_residuals(walk.nominal)),
        stability=certify_run(walk.problem, walk.plan, r) if stability else None)


def _sole_report(walk: Walk) -> dict[str, object]:
    """The commanded wrench against the true sole, and joint torque saturation."""
    r = walk.result
    n = len(r.t)
    cm = r.command_margins if len(r.command_margins) == n else np.zeros((n, 5))
    tol = 1e-6
    outside = int(np.count_nonzero(np.any(cm < -tol, axis=1))) if n else 0
    excess = tuple(float(max(0.0, -cm[:, j].min())) if n else 0.0 for j in (2, 3, 4))
    limit = walk.biped.torque_limit
    sat = int(np.count_nonzero(np.any(np.abs(r.tau[:, :6]) >= limit * (1 - 1e-3), axis=1))) \
        if n else 0
    return {"sole_outside": (outside, n), "sole_excess": excess, "torque_saturated": sat,
            **_cop_report(walk)}


def centre_of_pressure(moment: np.ndarray, force: np.ndarray) -> np.ndarray:
    """CoP − ankle point (x, y) per tick [m] (n, 2) from the moment about the ankle and the
    force, world frame (``contact_limits``: (−τ_y / f_z, τ_x / f_z)); NaN where f_z ≤ 0."""
    fz = np.where(force[:, 2] > 0.0, force[:, 2], np.nan)
    return np.column_stack([-moment[:, 1] / fz, moment[:, 0] / fz])


def _cop_report(walk: Walk) -> dict[str, object]:
    """The measured CoP against the commanded one (:attr:`Summary.cop_gap`)."""
    r = walk.result
    n = len(r.t)
    edge = int(np.count_nonzero(np.min(r.margins[:, 2:4], axis=1) < 1e-3)) if n else 0
    if len(r.ground_moment) != n or len(r.command_force) != n or n == 0:
        return {"cop_at_edge": edge}
    loaded = LOADED * walk.biped.mass * 9.81
    ok = (r.force[:, 2] > loaded) & (r.command_force[:, 2] > loaded)
    if not ok.any():
        return {"cop_at_edge": edge}
    gap = (centre_of_pressure(r.ground_moment[ok], r.force[ok])
           - centre_of_pressure(r.tau[ok, 6:9], r.command_force[ok]))
    rms = np.sqrt(np.mean(gap**2, axis=0))
    return {"cop_gap": (float(rms[0]), float(rms[1]), float(np.linalg.norm(gap, axis=1).max())),
            "cop_at_edge": edge}
