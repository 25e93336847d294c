"""The summary table of a walk: steps, landing errors, tracking errors, torques, re-plans."""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from phasewalk.model.layout import BipedFrame
from phasewalk.problem import Stance
from phasewalk.sim.result import EventKind
from phasewalk.sim.walk import Walk

__all__ = ["GROUPS", "StepLanding", "Summary", "summarize"]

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
        replans: Number of re-plans, and of failed re-plans.
        replan_latency: Largest re-planning latency [s] (NaN without re-plans).
        tick_median: Median controller time per tick [s].
        tick_max: Largest controller time per tick [s].
        real_time_factor: Simulated over wall-clock time [-].
        engine: Physics engine of the run.
        sole_outside: Ticks at which the controller's commanded (τ_ankle, f) asks for more
            than the true sole can produce (a centre of pressure off the sole, yaw beyond the
            wrench cone, slip or pull), and the number of ticks.
        sole_excess: Worst excess beyond the sole: CoP x [m], CoP y [m], yaw [N·m] (0 where
            never outside).
        torque_saturated: Ticks with a hip or knee torque at its limit (within 0.1 %).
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
    engine: str = "pinocchio"
    sole_outside: tuple[int, int] = (0, 0)
    sole_excess: tuple[float, float, float] = (0.0, 0.0, 0.0)
    torque_saturated: int = 0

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
        lines.append(f"joint torque saturation: {self.torque_saturated} ticks "
                     f"({100.0 * self.torque_saturated / max(n, 1):.1f} %); engine {self.engine}")
        lat = "-" if np.isnan(self.replan_latency) else f"{1e3 * self.replan_latency:.2f} ms"
        lines.append(f"re-plans: {self.replans[0]} (failed {self.replans[1]}), largest latency "
                     f"{lat}")
        lines.append(f"controller tick: median {1e6 * self.tick_median:.1f} µs, max "
                     f"{1e6 * self.tick_max:.1f} µs; real-time factor "
                     f"{self.real_time_factor:.2f} (simulated s per wall-clock s: "
                     f"{'faster' if self.real_time_factor > 1 else 'slower'} than real time)")
        return "\n".join(lines)


def _norms(y: np.ndarray) -> np.ndarray:
    return np.stack([np.linalg.norm(y[:, sl], axis=1) for _, sl, _ in GROUPS], axis=1)


def summarize(walk: Walk) -> Summary:
    """The figures of a walk (see :class:`Summary`)."""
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
        real_time_factor=r.real_time_factor, engine=r.engine, **_sole_report(walk))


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
    return {"sole_outside": (outside, n), "sole_excess": excess, "torque_saturated": sat}
