r"""The terrain sweep: many seeded random walks, their success rate, failures and errors.

Run i of a sweep with seed s draws, from ``numpy.random.default_rng([s, i])`` (so a run does
not depend on how many others there are), a terrain height for every foothold after the first
uniformly in [−h, h] (h = 0.15 m, Section 7.2's range; the first foothold stays at 0) and an
apex velocity for every keyframe uniformly in [v_min, v_max] (default: the range of the base
problem's own keyframe apex velocities). Foothold positions, CoM heights and everything else
are the base problem's. Each run is simulated to its last landing (or for ``duration``),
with re-planning on or off. Each run's record keeps its drawn terrain heights [m] and apex
velocities [m/s] (``inputs``) and, when it failed, the step and the full message. Because run
i does not depend on the number of runs, a sweep grows: rerunning it with more runs keeps the
finished ones and adds the rest.
"""

from __future__ import annotations

import dataclasses
import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from phasewalk.exceptions import PhasewalkError
from phasewalk.problem import Problem, problem_to_dict
from phasewalk.robustness.pool import Pool, execute
from phasewalk.robustness.runs import RunRecord, RunSpec, RunStore

__all__ = ["TerrainConfig", "TerrainStats", "random_problem", "terrain_stats", "terrain_sweep"]

_GROUPS = ("hip [m]", "trunk [rad]", "swing [m]")


@dataclass(frozen=True, slots=True)
class TerrainConfig:
    """A terrain sweep.

    Attributes:
        runs: Number of random walks.
        seed: Base seed.
        height: Terrain heights are drawn in [−height, height] [m].
        speed_min: Smallest apex velocity drawn [m/s]; None for the problem's smallest.
        speed_max: Largest apex velocity drawn [m/s]; None for the problem's largest.
        replan: Re-planning on (the problem's strategy) or off.
        duration: Simulated time per run [s]; None to the last landing.
    """

    runs: int = 100
    seed: int = 0
    height: float = 0.15
    speed_min: float | None = None
    speed_max: float | None = None
    replan: bool = True
    duration: float | None = None

    def __post_init__(self) -> None:
        if self.runs < 1:
            raise PhasewalkError(f"terrain sweep: runs = {self.runs} must be >= 1")
        if not 0.0 <= self.height <= 0.5:
            raise PhasewalkError(f"terrain sweep: height = {self.height:g} m must be in [0, 0.5]")

    def speeds(self, problem: Problem) -> tuple[float, float]:
        """The apex-velocity range [m/s] for a base problem.

        Raises:
            PhasewalkError: If the range is empty or not positive.
        """
        v = [s.apex_velocity for s in problem.steps]
        lo = min(v) if self.speed_min is None else self.speed_min
        hi = max(v) if self.speed_max is None else self.speed_max
        if not 0.0 < lo <= hi:
            raise PhasewalkError(f"terrain sweep: apex velocity range [{lo:g}, {hi:g}] m/s is "
                                 "empty or not positive")
        return lo, hi

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return dataclasses.asdict(self)


def random_problem(problem: Problem, config: TerrainConfig, index: int) -> Problem:
    """Run ``index``'s random terrain and keyframe speeds (module docstring)."""
    rng = np.random.default_rng([config.seed, index])
    lo, hi = config.speeds(problem)
    n = len(problem.steps)
    heights = np.r_[0.0, rng.uniform(-config.height, config.height, n - 1)]
    speeds = rng.uniform(lo, hi, n)
    steps = tuple(dataclasses.replace(s, terrain_height=round(float(h), 4),
                                      apex_velocity=round(float(v), 4))
                  for s, h, v in zip(problem.steps, heights, speeds, strict=True))
    return problem.replace(name=f"{problem.name}_terrain{index}", steps=steps, push=None)


@dataclass(frozen=True, slots=True)
class TerrainStats:
    """What a terrain sweep found.

    Attributes:
        runs: Runs finished.
        successes: Runs that took every planned step.
        failures: Failure reason → count (reasons shortened to their kind).
        failure_steps: Failure kind → {step k → count} (steps counted from 1).
        lost: Runs whose worker died and that have no result (run again by the next call).
        rms_mean: Mean over successful runs of the settled RMS tracking error per output group
            (hip [m], trunk [rad], swing [m]).
        rms_max: Largest such RMS per group.
        final_mean: Mean final tracking error per group.
        foothold_mean: Mean over successful runs of the largest foothold error [m].
        foothold_max: Largest foothold error [m].
        replans: Total successful re-plans over all runs.
        replan_failure_runs: Runs with at least one failed re-plan.
    """

    runs: int
    successes: int
    failures: dict[str, int]
    rms_mean: tuple[float, ...]
    rms_max: tuple[float, ...]
    final_mean: tuple[float, ...]
    foothold_mean: float
    foothold_max: float
    replans: int
    replan_failure_runs: int
    failure_steps: dict[str, dict[int, int]] = dataclasses.field(default_factory=dict)
    lost: int = 0

    @property
    def success_rate(self) -> float:
        """successes / runs [-]."""
        return self.successes / self.runs if self.runs else math.nan

    def table(self) -> str:
        """Plain-text summary."""
        lines = [f"runs {self.runs}, completed {self.successes} "
                 f"({100 * self.success_rate:.1f} %), re-plans {self.replans}, runs with a "
                 f"failed re-plan {self.replan_failure_runs}"]
        if self.lost:
            lines.append(f"LOST {self.lost} runs (their worker died; run the same command "
                         "again to run them)")
        if self.failures:
            lines.append("failures (count, kind, at step k: count):")
            for reason, n in sorted(self.failures.items(), key=lambda kv: -kv[1]):
                at = self.failure_steps.get(reason, {})
                where = ", ".join(f"{k}: {m}" for k, m in sorted(at.items()))
                lines.append(f"  {n:>4}  {reason}" + (f" (at step {where})" if where else ""))
        if self.rms_mean:
            lines.append("tracking error over completed runs (after the first touchdown):")
            lines.append(f"  {'group':<12} {'RMS mean':>9} {'RMS max':>9} {'final mean':>10}")
            for g, a, b, c in zip(_GROUPS, self.rms_mean, self.rms_max, self.final_mean,
                                  strict=True):
                lines.append(f"  {g:<12} {a:>9.4f} {b:>9.4f} {c:>10.4f}")
            lines.append(f"  foothold error: mean of per-run max {self.foothold_mean:.4f} m, "
                         f"max {self.foothold_max:.4f} m")
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        d = dataclasses.asdict(self)
        d["success_rate"] = self.success_rate
        return d


def _kind(reason: str) -> str:
    """A failure reason without its run-specific numbers and message (for counting)."""
    if reason.startswith("planning failed: "):
        return ": ".join(reason.split(": ", 2)[:2])
    head = reason.split(" (", 1)[0]
    return head.split(" within ", 1)[0] if head.startswith("no touchdown") else head


def terrain_stats(records: list[RunRecord]) -> TerrainStats:
    """Success rate, failure reasons and tracking-error statistics of finished runs."""
    lost = [r for r in records if r.lost]
    records = [r for r in records if not r.lost]
    ok = [r for r in records if r.survived]
    fails = Counter(_kind(r.reason) for r in records if not r.survived)
    steps: dict[str, Counter[int]] = {}
    for r in records:
        if not r.survived and r.failure_step is not None:
            steps.setdefault(_kind(r.reason), Counter())[r.failure_step] += 1
    rms = np.array([r.rms for r in ok if r.rms], dtype=float).reshape(-1, 3)
    fin = np.array([r.final for r in ok if r.final], dtype=float).reshape(-1, 3)
    foot = np.array([r.max_foothold_error for r in ok if math.isfinite(r.max_foothold_error)])
    have = len(rms) > 0
    return TerrainStats(
        len(records), len(ok), dict(fails),
        tuple(map(float, rms.mean(axis=0))) if have else (),
        tuple(map(float, rms.max(axis=0))) if have else (),
        tuple(map(float, fin.mean(axis=0))) if len(fin) else (),
        float(foot.mean()) if len(foot) else math.nan,
        float(foot.max()) if len(foot) else math.nan,
        sum(r.replans for r in records), sum(1 for r in records if r.replan_failures),
        {k: dict(c) for k, c in steps.items()}, len(lost))


def terrain_sweep(problem: Problem, config: TerrainConfig = TerrainConfig(), *,
                  store: RunStore | None = None, workers: int | None = None,
                  cluster: str | None = None, pool: Pool | None = None,
                  progress: Callable[[int, int, RunRecord], None] | None = None
                  ) -> tuple[TerrainStats, int]:
    """Run (or resume) a terrain sweep.

    Args:
        problem: The base problem.
        config: The sweep.
        store: Finished runs of an earlier, interrupted sweep and where new ones go; default
            in memory only.
        workers: Local processes (default ``os.cpu_count()``).
        cluster: Address of a Dask scheduler to run on instead (``phasewalk[cluster]``).
        pool: An open :class:`~phasewalk.robustness.pool.Pool` to run on instead of
            ``workers`` and ``cluster`` (left open).
        progress: Called after each newly finished run with (runs finished, runs, record).

    Returns:
        The statistics over all runs of the sweep, and how many simulations this call ran.
    """
    store = store if store is not None else RunStore(None, {})
    specs = []
    for i in range(config.runs):
        p = random_problem(problem, config, i)
        drawn = {"terrain_height": [s.terrain_height for s in p.steps],
                 "apex_velocity": [s.apex_velocity for s in p.steps]}
        specs.append(RunSpec(f"run{i:04d}", problem_to_dict(p), problem.base_dir,
                             config.replan, config.duration, drawn))
    keys = {s.key for s in specs}

    def done(record: RunRecord) -> None:
        if progress is not None:
            progress(sum(1 for k in store.records if k in keys), config.runs, record)

    ran = execute(specs, store, workers=workers, cluster=cluster, pool=pool, on_done=done)
    stats = terrain_stats([store.records.get(s.key) or store.lost[s.key] for s in specs])
    store.summary = stats.to_dict()
    store.save()
    return stats, ran
