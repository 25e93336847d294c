"""What a simulated run returns: per-tick arrays, events, impacts and the outcome.

A run that fails still returns everything up to the failure; ``outcome`` says how it ended.
Arrays are indexed by control tick (one row per tick).
"""

from __future__ import annotations

import enum
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from phasewalk.control.stability import ImpactRecord

__all__ = ["Event", "EventKind", "Outcome", "SimResult", "TickLog"]


class EventKind(enum.Enum):
    """Discrete things that happen during a run."""

    TOUCHDOWN = "touchdown"
    PUSH = "push"
    REPLAN = "replan"
    REPLAN_FAILED = "replan_failed"
    CONTACT_VIOLATION = "contact_violation"
    SOLVER_FAILURE = "solver_failure"
    FAILURE = "failure"


@dataclass(frozen=True, slots=True)
class Event:
    """One event of a run.

    Attributes:
        time: Simulation time [s].
        kind: What happened.
        text: One-line description.
        step: Index k of the step during which it happened.
        data: Numbers that go with it (e.g. the re-plan latency [s], the push [m/s]).
    """

    time: float
    kind: EventKind
    text: str
    step: int = 0
    data: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class Outcome:
    """How a run ended.

    Attributes:
        completed: True when every planned step was taken.
        reason: Empty on success, else the failure's name (e.g. ``"trunk too low"``).
        time: When the run ended [s].
        steps_taken: Number of touchdowns.
    """

    completed: bool
    reason: str
    time: float
    steps_taken: int


@dataclass(slots=True)
class TickLog:
    """Growing per-tick lists, turned into arrays by :meth:`freeze`."""

    t: list[float] = field(default_factory=list)
    step: list[int] = field(default_factory=list)
    stance: list[int] = field(default_factory=list)
    q: list[np.ndarray] = field(default_factory=list)
    v: list[np.ndarray] = field(default_factory=list)
    y: list[np.ndarray] = field(default_factory=list)
    dy: list[np.ndarray] = field(default_factory=list)
    p_ref: list[np.ndarray] = field(default_factory=list)
    tau: list[np.ndarray] = field(default_factory=list)
    force: list[np.ndarray] = field(default_factory=list)
    margins: list[np.ndarray] = field(default_factory=list)
    solve_time: list[float] = field(default_factory=list)
    bundle: list[int] = field(default_factory=list)
    active: list[np.ndarray] = field(default_factory=list)
    residual: list[float] = field(default_factory=list)
    command_margins: list[np.ndarray] = field(default_factory=list)
    ground_moment: list[np.ndarray] = field(default_factory=list)
    command_force: list[np.ndarray] = field(default_factory=list)

    def freeze(self) -> dict[str, np.ndarray]:
        """The lists as arrays (empty lists become empty arrays)."""
        return {name: np.asarray(getattr(self, name)) for name in self.__slots__}


@dataclass(frozen=True, slots=True)
class SimResult:
    """A simulated run.

    Attributes:
        t: Control-tick times [s], shape (T,).
        step: Step index k at each tick, shape (T,).
        stance: 0 for left stance, 1 for right stance, shape (T,).
        q: Configurations, shape (T, 12).
        v: Velocities, shape (T, 12).
        y: Output errors r(q) − p(t) of Eq. 20, shape (T, 9).
        dy: Their rates, shape (T, 9).
        p_ref: Nominal outputs p(t), shape (T, 9).
        tau: Commanded inputs (6 hip/knee torques, 3 stance-ankle torques) [N·m], (T, 9).
        force: Ground force on the stance foot [N], shape (T, 3) (the constraint force of the
            ideal foot; the measured contact force under MuJoCo).
        margins: Contact margins (friction, normal force, CoP x, CoP y, yaw), ≥ 0 when the
            foot holds, shape (T, 5).
        solve_time: Controller time per tick (QP data + solve) [s], shape (T,).
        bundle: CoM classification per tick: 0 in B(ε), 1 in R, 2 outside both, −1 not
            classified (the simulator alone does not classify), (T,).
        events: Events in time order.
        impacts: Pre/post-impact output errors at each touchdown.
        outcome: How the run ended.
        wall_time: Wall-clock time of the run [s].
        active: Per tick, which QP inequality groups are active (torque, friction, normal
            force, CoP x, CoP y, yaw; see ``control.ContactGroup``), shape (T, 6), bool.
        residual: Per tick, the QP's tracking residual ‖J_r v̇ + J̇_r v − r̈_des‖ (0 when the
            closed-form law is feasible) [m/s², rad/s²], shape (T,).
        reset_map: Δ_{f,x}(t, x_f⁻) of Eq. 12 for this run's impacts (for
            ``post_impact_analysis``), or None.
        command_margins: The five margins of the controller's commanded (τ_ankle, f) on the
            true sole: < 0 where it asks for a CoP or ankle torque the sole cannot produce,
            shape (T, 5).
        engine: Name of the physics engine that ran (``pinocchio`` or ``mujoco``).
        ground_moment: Ground moment on the stance foot about its ankle point, world frame
            [N·m], shape (T, 3): τ_ankle itself for the ideal foot, the measured contact
            wrench's under MuJoCo (with ``force``, the measured centre of pressure).
        command_force: The controller's commanded ground force f [N], shape (T, 3) (with
            ``tau[:, 6:9]``, the commanded centre of pressure).
    """

    t: np.ndarray
    step: np.ndarray
    stance: np.ndarray
    q: np.ndarray
    v: np.ndarray
    y: np.ndarray
    dy: np.ndarray
    p_ref: np.ndarray
    tau: np.ndarray
    force: np.ndarray
    margins: np.ndarray
    solve_time: np.ndarray
    bundle: np.ndarray
    events: tuple[Event, ...]
    impacts: tuple[ImpactRecord, ...]
    outcome: Outcome
    wall_time: float
    active: np.ndarray = field(default_factory=lambda: np.zeros((0, 6), dtype=bool))
    residual: np.ndarray = field(default_factory=lambda: np.zeros(0))
    command_margins: np.ndarray = field(default_factory=lambda: np.zeros((0, 5)))
    engine: str = "pinocchio"
    ground_moment: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    command_force: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    reset_map: Callable[[float, np.ndarray], np.ndarray] | None = field(default=None,
                                                                      repr=False)

    @property
    def real_time_factor(self) -> float:
        """Simulated time over wall-clock time [-]."""
        if self.wall_time <= 0 or len(self.t) == 0:
            return float("nan")
        return float(self.t[-1] - self.t[0]) / self.wall_time

    def convergence_time(self, threshold: float, outputs: slice = slice(0, 3)) -> float | None:
        """First tick time after which ‖y[outputs]‖ stays below ``threshold`` to the end [s].

        Args:
            threshold: Bound on the norm of the selected output errors (hip position by
                default) [m or rad].
            outputs: Which of the nine outputs.

        Returns:
            The time, or None if the error is above the threshold at the last tick.
        """
        if len(self.t) == 0:
            return None
        above = np.flatnonzero(np.linalg.norm(self.y[:, outputs], axis=1) >= threshold)
        if above.size == 0:
            return float(self.t[0])
        if above[-1] == len(self.t) - 1:
            return None
        return float(self.t[above[-1] + 1])

    def events_of(self, kind: EventKind) -> tuple[Event, ...]:
        """The events of one kind."""
        return tuple(e for e in self.events if e.kind is kind)
