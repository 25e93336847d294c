r"""The push map by bisection: the largest CoM velocity jump survived, by phase and strategy.

For each cell — a step k of the plan, a phase of that step, a direction (sagittal x or lateral
y), a sign and a re-planning strategy — the magnitude of the velocity jump Δ [m/s] is bisected
on the grid {0, tol, 2 tol, …, max}: first ``max`` is tried (survived → the cell's limit is
``max``), then the bracket [last survived, first failed] is halved until it is one grid step
wide. The cell's ``limit`` is the largest magnitude survived and ``first_failure`` the smallest
failed one found, ``tol`` above it. Survival is not assumed monotone; the bisection reports the
boundary it found, and every probe is kept.

Started bisection (``push_map(..., start=other_map)``): to compare a strategy with another
(re-planning off) at a fraction of the simulations, each cell's first probe is the other map's
limit L of that cell. Survived at L: L + tol is tried, and ``max`` if that survives too, then
the bracket is halved as above. Failed at L: L − tol is tried, and the bracket [0, L − tol]
is halved if that fails too. A cell as good as the other one costs two probes, and the
comparison (at least as good within one grid step, how much better) is exact on the grid.

A probe's key names its strategy, step, push position, direction and magnitude on the ``tol``
grid, so a map grows: rerunning with more steps, phases, directions or strategies (same
``max`` and ``tol``) reuses every probe already in the file. A probe whose worker died and
could not be re-run leaves its cell *lost* (shown as ``lost``; the next run retries it).

The grid, phases, strategies and results are in :mod:`~phasewalk.robustness.push_cells`.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, wait
from dataclasses import dataclass, field
from typing import Any

from phasewalk.planner.keyframes import plan
from phasewalk.problem import Problem, Push, problem_to_dict
from phasewalk.robustness.pool import Pool
from phasewalk.robustness.push_cells import (
    Direction,
    PushCell,
    PushMap,
    PushMapConfig,
    Strategy,
    probe_duration,
    push_phases,
    strategy_problem,
)
from phasewalk.robustness.runs import RunRecord, RunSpec, RunStore

__all__ = ["push_map"]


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
    durations = {k: probe_duration(nominal, k) for k in config.steps}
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
