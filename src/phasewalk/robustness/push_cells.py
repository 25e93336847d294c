r"""The push map's grid and results: directions, strategies, phases, cells, the map.

For each cell — a step k of the plan, a phase of that step, a direction (sagittal x or lateral
y), a sign and a re-planning strategy — :func:`~phasewalk.robustness.bisection.push_map`
bisects the magnitude of the velocity jump Δ [m/s] (see :mod:`~phasewalk.robustness.bisection`).

Phases. Step k runs from the sagittal CoM position x₀ at ζ_{k−1} to its switch position x_s
(the plan's :class:`~phasewalk.planner.StepPlan`); phase i of n puts the push at
x = x₀ + (i + ½)/n · (x_s − x₀) (``Push.at_x``: the first control tick with the CoM estimate
p_H + δ past it).

Survival. Each probe simulates until the end of step k + 2 (two steps after the pushed one, or
the plan's last landing): survived means no failure until then (:func:`probe_duration`).

Strategies (:class:`Strategy`): off, keyframe (H = 1), CoM surface (H = 1), and the combined
keyframe + CoM-surface re-plan with a 1-, 2- and 3-step horizon.
"""

from __future__ import annotations

import dataclasses
import enum
from dataclasses import dataclass
from typing import Any

from phasewalk.exceptions import PhasewalkError
from phasewalk.planner.keyframes import Plan
from phasewalk.problem import Problem, ReplanStrategy

__all__ = ["Direction", "PushCell", "PushMap", "PushMapConfig", "Strategy", "probe_duration",
           "push_phases", "strategy_problem"]


class Direction(enum.Enum):
    """Direction of the CoM velocity jump."""

    X = "x"
    """Sagittal."""
    Y = "y"
    """Lateral."""

    @property
    def axis(self) -> int:
        """Index in (ẋ, ẏ, ż)."""
        return 0 if self is Direction.X else 1


class Strategy(enum.Enum):
    """How the pushed walk re-plans."""

    OFF = "off"
    """No re-planning."""
    KEYFRAME = "keyframe"
    """Next keyframe (foot placement, apex velocity), H = 1."""
    COM_SURFACE = "com_surface"
    """Next CoM surface, H = 1."""
    H1 = "h1"
    """Combined keyframe + CoM surface, 1-step horizon."""
    H2 = "h2"
    """Combined, 2-step horizon."""
    H3 = "h3"
    """Combined, 3-step horizon."""


_REPLAN = {Strategy.KEYFRAME: (ReplanStrategy.KEYFRAME, 1),
           Strategy.COM_SURFACE: (ReplanStrategy.COM_SURFACE, 1),
           Strategy.H1: (ReplanStrategy.COMBINED, 1), Strategy.H2: (ReplanStrategy.COMBINED, 2),
           Strategy.H3: (ReplanStrategy.COMBINED, 3)}


def strategy_problem(problem: Problem, strategy: Strategy) -> tuple[Problem, bool]:
    """The problem with a strategy's re-planning settings, and whether re-planning is on."""
    if strategy is Strategy.OFF:
        return problem, False
    kind, horizon = _REPLAN[strategy]
    r = dataclasses.replace(problem.replanning, strategy=kind, horizon=horizon)
    return problem.replace(replanning=r,
                           simulation=dataclasses.replace(problem.simulation, replan=True)), True


@dataclass(frozen=True, slots=True)
class PushMapConfig:
    """The extent of a push map.

    Attributes:
        steps: Step indices k of the plan to push in.
        phases: Phases per step (≥ 1).
        strategies: Re-planning strategies.
        directions: Push directions.
        max_speed: Largest magnitude tried [m/s].
        tol: Bisection resolution [m/s].
    """

    steps: tuple[int, ...] = (3,)
    phases: int = 8
    strategies: tuple[Strategy, ...] = (Strategy.OFF, Strategy.KEYFRAME)
    directions: tuple[Direction, ...] = (Direction.X, Direction.Y)
    max_speed: float = 1.0
    tol: float = 0.01

    def __post_init__(self) -> None:
        if self.phases < 1:
            raise PhasewalkError(f"push map: phases = {self.phases} must be >= 1")
        if not (0.0 < self.tol <= self.max_speed):
            raise PhasewalkError(f"push map: need 0 < tol ({self.tol:g}) <= max "
                                 f"({self.max_speed:g}) m/s")
        if not (self.steps and self.strategies and self.directions):
            raise PhasewalkError("push map: steps, strategies and directions must not be empty")

    @classmethod
    def quick(cls) -> PushMapConfig:
        """A tiny map for tests: 2 phases, sagittal, re-planning off, tol 0.05 m/s."""
        return cls(phases=2, strategies=(Strategy.OFF,),
                   directions=(Direction.X,), max_speed=1.0, tol=0.05)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return {"steps": list(self.steps), "phases": self.phases,
                "strategies": [s.value for s in self.strategies],
                "directions": [d.value for d in self.directions],
                "max_speed": self.max_speed, "tol": self.tol}


@dataclass(frozen=True, slots=True)
class PushCell:
    """The bisection result of one (step, phase, direction, sign, strategy).

    Attributes:
        step: Step index k.
        phase: Fraction of the step's sagittal travel at the push, (i + ½)/n [-].
        at_x: Sagittal CoM position of the push [m].
        direction: Push direction.
        sign: +1 or −1.
        strategy: Re-planning strategy.
        limit: Largest magnitude survived [m/s] (0 when every probe failed).
        first_failure: Smallest failed magnitude found [m/s]; None when ``max`` survived.
        probes: (magnitude [m/s], survived, failure reason) of every simulation, in order.
        lost: True when a probe's worker died (the bisection stopped there; rerun the map).
    """

    step: int
    phase: float
    at_x: float
    direction: Direction
    sign: int
    strategy: Strategy
    limit: float
    first_failure: float | None
    probes: tuple[tuple[float, bool, str], ...]
    lost: bool = False

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return {"step": self.step, "phase": self.phase, "at_x": self.at_x,
                "direction": self.direction.value, "sign": self.sign,
                "strategy": self.strategy.value, "limit": self.limit,
                "first_failure": self.first_failure,
                "probes": [list(p) for p in self.probes], "lost": self.lost}


@dataclass(frozen=True, slots=True)
class PushMap:
    """A measured push map.

    Attributes:
        problem: Name of the pushed problem.
        config: Its extent.
        cells: One per (step, phase, direction, sign, strategy).
        simulations: Simulations run by the call that built it (0 when all were in the file).
    """

    problem: str
    config: PushMapConfig
    cells: tuple[PushCell, ...]
    simulations: int = 0

    def cell(self, step: int, phase: float, direction: Direction, sign: int,
             strategy: Strategy) -> PushCell:
        """The cell of a (step, phase, direction, sign, strategy)."""
        for c in self.cells:
            if (c.step, c.direction, c.sign, c.strategy) == (step, direction, sign, strategy) \
                    and abs(c.phase - phase) < 1e-9:
                return c
        raise KeyError((step, phase, direction, sign, strategy))

    def table(self) -> str:
        """One row per (step, phase, at_x); one column per direction, sign and strategy."""
        cols = [(d, s, st) for d in self.config.directions for s in (1, -1)
                for st in self.config.strategies]
        head = f"{'step':>4} {'phase':>5} {'x [m]':>6} | " + " ".join(
            f"{('+' if s > 0 else '-') + d.value + ' ' + st.value:>13}" for d, s, st in cols)
        lines = [f"push map of {self.problem}: largest survived CoM velocity jump [m/s] "
                 f"(bisection to {self.config.tol:g}, '>=' when {self.config.max_speed:g} "
                 "survived)", head, "-" * len(head)]
        rows = sorted({(c.step, c.phase, c.at_x) for c in self.cells})
        for k, ph, x in rows:
            vals = []
            for d, s, st in cols:
                c = self.cell(k, ph, d, s, st)
                mark = ">=" if c.first_failure is None else ""
                vals.append(f"{'lost' if c.lost else mark + format(c.limit, '.2f'):>13}")
            lines.append(f"{k:>4} {ph:>5.3f} {x:>6.3f} | " + " ".join(vals))
        return "\n".join(lines)

    @property
    def lost(self) -> int:
        """Cells left unfinished because a probe's worker died."""
        return sum(1 for c in self.cells if c.lost)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return {"problem": self.problem, "config": self.config.to_dict(),
                "cells": [c.to_dict() for c in self.cells], "lost_cells": self.lost}


def push_phases(nominal: Plan, step: int, n: int) -> list[tuple[float, float]]:
    """(phase fraction, push position x [m]) of the n phases of step k (module docstring).

    Raises:
        PhasewalkError: If the plan has no step k.
    """
    matches = [s for s in nominal.steps if s.index == step]
    if not matches:
        raise PhasewalkError(f"push map: the plan has no step {step} (steps "
                             f"{nominal.steps[0].index}..{nominal.steps[-1].index})")
    s = matches[0]
    x0, xs = s.start_state[0], s.switch_state[0]
    return [((i + 0.5) / n, x0 + (i + 0.5) / n * (xs - x0)) for i in range(n)]


def probe_duration(nominal: Plan, step: int) -> float:
    """Simulated time [s] until the end of step k + 2 (or the plan's end)."""
    pos = [s.index for s in nominal.steps].index(step)
    end = nominal.steps[min(pos + 2, len(nominal.steps) - 1)].t_end
    return end - nominal.t_start
