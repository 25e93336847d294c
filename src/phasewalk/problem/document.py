"""The whole problem: :class:`Problem`, the document whose tables are the sections."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from phasewalk.exceptions import ProblemError
from phasewalk.problem.fields import _f, _validate
from phasewalk.problem.sections import (
    Control,
    InitialError,
    Physics,
    Planner,
    Push,
    Replanning,
    Robot,
    Robustness,
    Simulation,
    Step,
    Trajectory,
)

__all__ = ["Problem"]

_SKIP_IN_FILE = {"base_dir"}


@dataclass(frozen=True, slots=True)
class Problem:
    """A whole planning-and-control problem.

    Attributes:
        name: Short name, used for output files.
        steps: The walking steps k = 1..N, in order.
        planner: Planner settings.
        robustness: Bundle settings.
        replanning: Re-planning settings.
        trajectory: Trajectory-generator settings.
        control: Controller settings.
        initial_error: Initial tracking error.
        push: Optional disturbance.
        simulation: Simulator settings.
        physics: Physics engine and ground.
        robot: Robot model.
        base_dir: Folder that relative paths refer to (the problem file's folder).
    """

    name: str = _f("problem")
    steps: tuple[Step, ...] = _f((), min_length=2)
    planner: Planner = _f(Planner())
    robustness: Robustness = _f(Robustness())
    replanning: Replanning = _f(Replanning())
    trajectory: Trajectory = _f(Trajectory())
    control: Control = _f(Control())
    initial_error: InitialError = _f(InitialError())
    push: Push | None = _f(None)
    simulation: Simulation = _f(Simulation())
    physics: Physics = _f(Physics())
    robot: Robot = _f(Robot())
    base_dir: str = _f(".")

    def __post_init__(self) -> None:
        _validate(self)
        for k in range(1, len(self.steps)):
            if self.steps[k].foot_x <= self.steps[k - 1].foot_x:
                raise ProblemError(f"steps[k={k + 1}].foot_x", self.steps[k].foot_x,
                                   f"must be > steps[k={k}].foot_x = "
                                   f"{self.steps[k - 1].foot_x:g} [m] (footholds increase)")
        if self.steps and self.planner.initial_x >= self.steps[0].foot_x:
            raise ProblemError("planner.initial_x", self.planner.initial_x,
                               f"must be < steps[k=1].foot_x = {self.steps[0].foot_x:g} [m]")

    @property
    def n_steps(self) -> int:
        """Number of walking steps N."""
        return len(self.steps)

    def urdf_path(self) -> Path | None:
        """The robot URDF's resolved path, or None for the bundled biped."""
        if not self.robot.urdf:
            return None
        p = Path(self.robot.urdf)
        return p if p.is_absolute() else Path(self.base_dir) / p

    def replace(self, **changes: Any) -> Problem:
        """A copy with some top-level fields replaced (validated again)."""
        return dataclasses.replace(self, **changes)
