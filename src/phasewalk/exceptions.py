"""Errors raised by phasewalk.

Every error derives from :class:`PhasewalkError`, so a caller (or the CLI) can catch one class
and print one line. Subclasses carry the data that explains the failure: the offending field and
value of a problem, or the solver and its status for a failed optimization.
"""

from __future__ import annotations

from typing import Any

__all__ = [
    "ControlError",
    "ModelError",
    "PhasewalkError",
    "PlanningError",
    "ProblemError",
    "ReplanError",
    "SimulationError",
    "SolverError",
    "TrajectoryError",
    "UnreachableError",
]


class PhasewalkError(Exception):
    """Root of every error phasewalk raises on purpose."""


class ProblemError(PhasewalkError, ValueError):
    """A problem field holds a value that is not allowed.

    Attributes:
        field: Dotted path of the field, e.g. ``steps[3].apex_velocity``.
        value: The offending value.
        allowed: What would be accepted, in words (e.g. ``"must be > 0"``).
    """

    def __init__(self, field: str, value: Any, allowed: str) -> None:
        self.field = field
        self.value = value
        self.allowed = allowed
        super().__init__(f"{field} = {value!r}: {allowed}")

    def prefixed(self, prefix: str) -> ProblemError:
        """Return the same error with ``prefix`` prepended to the field path."""
        sep = "" if self.field.startswith("[") else "."
        return type(self)(f"{prefix}{sep}{self.field}" if prefix else self.field,
                          self.value, self.allowed)


class PlanningError(PhasewalkError):
    """The reduced-order planner cannot build a plan (e.g. no switch state between two steps)."""


class ModelError(PhasewalkError):
    """The robot model cannot be loaded or does not have what phasewalk needs."""


class UnreachableError(ModelError):
    """An inverse-kinematics target lies outside the robot's workspace or joint limits."""


class SolverError(PhasewalkError):
    """A numerical solver (IPOPT, ProxSuite, ...) did not succeed.

    Attributes:
        solver: Name of the solver, e.g. ``"ipopt"`` or ``"proxqp"``.
        status: The solver's own status string.
        detail: Extra context (which step, which problem).
    """

    def __init__(self, solver: str, status: str, detail: str = "") -> None:
        self.solver = solver
        self.status = status
        self.detail = detail
        msg = f"{solver} failed with status {status!r}"
        super().__init__(f"{msg}: {detail}" if detail else msg)


class ReplanError(SolverError):
    """The re-planning horizon NLP failed; the caller keeps the previous plan."""


class TrajectoryError(SolverError):
    """The Algorithm 2 trajectory-generation NLP failed for a step."""


class ControlError(SolverError):
    """The controller's torque QP failed."""


class SimulationError(PhasewalkError):
    """The simulator was asked for something it cannot do (not a walking failure: those are
    recorded in the result)."""
