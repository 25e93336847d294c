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

__all__ = ["TICK_COLUMNS", "Event", "EventKind", "Outcome", "SimResult", "TickLog"]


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


TICK_COLUMNS: tuple[tuple[str, int], ...] = (
    ("t", 1), ("step", 1), ("stance", 1), ("q", 12), ("v", 12), ("y", 9), ("dy", 9),
    ("p_ref", 9), ("tau", 9), ("command_force", 3), ("force", 3), ("margins", 5),
    ("command_margins", 5), ("ground_moment", 3), ("solve_time", 1), ("bundle", 1),
    ("active", 6), ("residual", 1))
"""The per-tick arrays of :class:`SimResult` a :class:`TickLog` holds, with their widths
(``tau`` and ``command_force`` adjacent, as (τ, τ_ankle, f) are in the QP's variables)."""

_INTEGER = {"step", "stance", "bundle"}


class TickLog:
    """Per-tick rows in one preallocated float array (grown by doubling), one row per tick.

    :meth:`row` hands out the next row (a view to fill); :attr:`columns` maps each name of
    :data:`TICK_COLUMNS` to its column slice; :meth:`freeze` returns the arrays.

    Args:
        capacity: Rows allocated at first.
    """

    __slots__ = ("_data", "columns", "n")

    def __init__(self, capacity: int = 1024) -> None:
        self.columns: dict[str, slice] = {}
        start = 0
        for name, width in TICK_COLUMNS:
            self.columns[name] = slice(start, start + width)
            start += width
        self._data = np.zeros((max(int(capacity), 1), start))
        self.n = 0

    def __len__(self) -> int:
        return self.n

    def row(self) -> np.ndarray:
        """The next row (a view; every column must be written)."""
        if self.n == len(self._data):
            self._data = np.concatenate([self._data, np.zeros_like(self._data)])
        self.n += 1
        return self._data[self.n - 1]

    def freeze(self) -> dict[str, np.ndarray]:
        """The logged rows as arrays by name (copies): scalar columns 1-D, ``step``,
        ``stance`` and ``bundle`` integer, ``active`` bool."""
        data = self._data[:self.n]
        out: dict[str, np.ndarray] = {}
        for name, width in TICK_COLUMNS:
            block = data[:, self.columns[name]]
            block = block[:, 0].copy() if width == 1 else block.copy()
            if name in _INTEGER:
                block = block.astype(int)
            elif name == "active":
                block = block.astype(bool)
            out[name] = block
        return out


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
