r"""The push map: the largest CoM velocity jump survived, by phase of the step and strategy.

For each cell — a step k of the plan, a phase of that step, a direction (sagittal x or lateral
y), a sign and a re-planning strategy — the magnitude of the velocity jump Δ [m/s] is bisected
on the grid {0, tol, 2 tol, …, max}: first ``max`` is tried (survived → the cell's limit is
``max``), then the bracket [last survived, first failed] is halved until it is one grid step
wide. The cell's ``limit`` is the largest magnitude survived and ``first_failure`` the smallest
failed one found, ``tol`` above it. Survival is not assumed monotone; the bisection reports the
boundary it found, and every probe is kept.

Phases. Step k runs from the sagittal CoM position x₀ at ζ_{k−1} to its switch position x_s
(the plan's :class:`~phasewalk.planner.StepPlan`); phase i of n puts the push at
x = x₀ + (i + ½)/n · (x_s − x₀) (``Push.at_x``: the first control tick with the CoM estimate
p_H + δ past it).

Started bisection (``push_map(..., start=other_map)``): to compare a strategy with another
(re-planning off) at a fraction of the simulations, each cell's first probe is the other map's
limit L of that cell. Survived at L: L + tol is tried, and ``max`` if that survives too, then
the bracket is halved as above. Failed at L: L − tol is tried, and the bracket [0, L − tol]
is halved if that fails too. A cell as good as the other one costs two probes, and the
comparison (at least as good within one grid step, how much better) is exact on the grid.

Survival. Each probe simulates until the end of step k + 2 (two steps after the pushed one, or
the plan's last landing): survived means no failure until then.

Strategies (:class:`Strategy`): off, keyframe (H = 1), CoM surface (H = 1), and the combined
keyframe + CoM-surface re-plan with a 1-, 2- and 3-step horizon.

A probe's key names its strategy, step, push position, direction and magnitude on the ``tol``
grid, so a map grows: rerunning with more steps, phases, directions or strategies (same
``max`` and ``tol``) reuses every probe already in the file. A probe whose worker died and
could not be re-run leaves its cell *lost* (shown as ``lost``; the next run retries it).
"""

from __future__ import annotations

import dataclasses
import enum
import logging
import os
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, wait
from dataclasses import dataclass, field
from typing import Any

from phasewalk.exceptions import PhasewalkError
from phasewalk.planner.keyframes import Plan, plan
from phasewalk.problem import Problem, Push, ReplanStrategy, problem_to_dict
from phasewalk.robustness.pool import Pool
from phasewalk.robustness.runs import RunRecord, RunSpec, RunStore

__all__ = ["Direction", "PushCell", "PushMap", "PushMapConfig", "Strategy", "push_map",
           "push_phases", "strategy_problem"]

_LOG = logging.getLogger(__name__)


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


def _duration(nominal: Plan, step: int) -> float:
    """Simulated time [s] until the end of step k + 2 (or the plan's end)."""
    pos = [s.index for s in nominal.steps].index(step)
    end = nominal.steps[min(pos + 2, len(nominal.steps) - 1)].t_end
    return end - nominal.t_start


@dataclass(slots=True)
class _Bisection:
    """Bisection state of one cell on the integer grid of ``tol``."""

    step: int
    phase: float
    at_x: float
    direction: Direction
    sign: int
    strategy: Strategy
    top: int
    lo: int = 0
    hi: int | None = None
    probe: int | None = None
    probes: list[tuple[float, bool, str]] = field(default_factory=list)
    lost: bool = False
    start: int | None = None
    _stage: int = 0

    def __post_init__(self) -> None:
        self.probe = self.top if self.start is None else min(max(self.start, 1), self.top)
        if self.probe == self.top:  # the plain bisection
            self._stage = 2

    def key(self, m: int) -> str:
        return (f"{self.strategy.value}|k{self.step}|x{self.at_x:.4f}|{self.direction.value}"
                f"{'+' if self.sign > 0 else '-'}|{m}")

    def update(self, record: RunRecord, tol: float) -> None:
        m = self.probe
        assert m is not None
        if record.lost:
            self.lost, self.probe = True, None
            return
        self.probes.append((round(m * tol, 10), record.survived, record.reason))
        if record.survived:
            self.lo = max(self.lo, m)
        else:
            self.hi = m if self.hi is None else min(self.hi, m)
        if self.start is not None and self._stage < 2 and m < self.top:
            # a started bisection (module docstring): the start, then one grid step past it
            # in the direction it went, then ``max`` if it survived that too
            self._stage += 1
            if self.hi is None:
                self.probe = m + 1 if self._stage == 1 else self.top
                return
            if self._stage == 1 and self.lo == 0 and m > 1:
                self.probe = m - 1
                return
        if self.hi is None or self.hi - self.lo <= 1:
            self.probe = None
        else:
            self.probe = (self.lo + self.hi) // 2

    def cell(self, tol: float) -> PushCell:
        return PushCell(self.step, self.phase, self.at_x, self.direction, self.sign,
                        self.strategy, round(self.lo * tol, 10),
                        None if self.hi is None else round(self.hi * tol, 10),
                        tuple(self.probes), self.lost)


def push_map(problem: Problem, config: PushMapConfig = PushMapConfig(), *,
             store: RunStore | None = None, workers: int | None = None,
             cluster: str | None = None, pool: Pool | None = None,
             progress: Callable[[int, int, RunRecord], None] | None = None,
             start: PushMap | None = None) -> PushMap:
    """Measure a push map (module docstring).

    Args:
        problem: The walk to push (its own push, if any, is replaced).
        config: The extent.
        store: Finished probes (from an earlier, interrupted run of the same map) and where new
            ones are written; default in memory only.
        workers: Local processes (default ``os.cpu_count()``).
        cluster: Address of a Dask scheduler to run on instead (``phasewalk[cluster]``).
        pool: An open :class:`~phasewalk.robustness.pool.Pool` to run on instead of
            ``workers`` and ``cluster`` (left open).
        progress: Called after each probe with (probes done, upper bound of probes, record).
        start: A measured map (e.g. re-planning off) whose cell limits are each cell's first
            probe (module docstring), or None.

    Raises:
        PhasewalkError: If the problem cannot be planned or has no step of ``config.steps``.
    """
    store = store if store is not None else RunStore(None, {})
    nominal = plan(problem)
    top = int(round(config.max_speed / config.tol))
    cells: list[_Bisection] = []
    base_dicts: dict[Strategy, tuple[dict[str, Any], bool]] = {}
    for st in config.strategies:
        p, on = strategy_problem(problem, st)
        base_dicts[st] = (problem_to_dict(p.replace(push=None)), on)
    durations = {k: _duration(nominal, k) for k in config.steps}
    for k in config.steps:
        for ph, x in push_phases(nominal, k, config.phases):
            for d in config.directions:
                for sign in (1, -1):
                    for st in config.strategies:
                        first = None
                        if start is not None:
                            ref = next((c for c in start.cells if c.step == k
                                        and abs(c.at_x - x) < 1e-6 and c.direction is d
                                        and c.sign == sign), None)
                            first = None if ref is None else int(round(ref.limit / config.tol))
                        cells.append(_Bisection(k, ph, x, d, sign, st, top, start=first))
    per_cell = 1 + max(1, (top - 1).bit_length())
    total = len(cells) * per_cell
    done = 0

    def spec(c: _Bisection) -> RunSpec:
        assert c.probe is not None
        data, on = base_dicts[c.strategy]
        dv = [0.0, 0.0, 0.0]
        dv[c.direction.axis] = c.sign * c.probe * config.tol
        data = dict(data, push=problem_to_dict(Push(tuple(dv), at_x=c.at_x)))  # type: ignore[arg-type]
        return RunSpec(c.key(c.probe), data, problem.base_dir, on, durations[c.step])

    simulations = 0
    own = pool is None
    run_on = pool if pool is not None else Pool(workers or os.cpu_count(), cluster)
    try:
        running: dict[Future[RunRecord], _Bisection] = {}
        ready = list(cells)
        while ready or running:
            for c in ready:
                while c.probe is not None and c.key(c.probe) in store.records:
                    c.update(store.records[c.key(c.probe)], config.tol)
                    done += 1
                if c.probe is not None:
                    simulations += 1
                    running[run_on.submit(spec(c))] = c
            ready = []
            if not running:
                break
            finished, _ = wait(list(running), return_when=FIRST_COMPLETED)
            for f in finished:
                c = running.pop(f)
                record = f.result()
                store.add(record)
                c.update(record, config.tol)
                done += 1
                if progress is not None:
                    progress(done, max(total, done), record)
                ready.append(c)
    finally:
        if own:
            run_on.close()
    result = PushMap(problem.name, config, tuple(c.cell(config.tol) for c in cells), simulations)
    store.summary = result.to_dict()
    store.save()
    return result
