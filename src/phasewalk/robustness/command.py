"""``phasewalk sweep push|terrain``: parsed arguments → sweep → report text and exit status.

The parser entries live in :mod:`phasewalk.cli`; :func:`sweep` checks every argument first
(before loading the problem or starting any simulation), runs the chosen sweep, writes its
JSON (resumable: rerunning the same command continues an interrupted sweep, and a sweep grown
to more runs, phases or strategies keeps what it has) and returns the report for the CLI to
print. Progress lines go to the ``progress`` callback (stderr in the CLI).

Defaults. ``--problem`` defaults to the bundled ``push_recovery.toml`` (push) or
``uneven_terrain.toml`` (terrain) wherever the command runs. ``--quick`` is a preset (push:
steps 3, 2 phases, sagittal, off, max 1, tol 0.05; terrain: 4 runs) and refuses options it
would override.
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Callable
from pathlib import Path

from phasewalk.atomic import check_writable
from phasewalk.bundled import bundled_problem
from phasewalk.exceptions import PhasewalkError
from phasewalk.problem import Problem, load_problem, problem_to_dict
from phasewalk.robustness.pool import Pool
from phasewalk.robustness.push_cells import Direction, PushMapConfig, Strategy
from phasewalk.robustness.runs import RunRecord, RunStore

__all__ = ["PUSH_DEFAULTS", "TERRAIN_DEFAULTS", "sweep"]

PUSH_DEFAULTS = {"steps": "3", "phases": 8, "strategies": "off,keyframe", "directions": "x,y",
                 "max": 1.0, "tol": 0.01}
"""Defaults of ``sweep push`` options that ``--quick`` replaces (the parser leaves them None)."""
TERRAIN_DEFAULTS = {"runs": 100}
"""Defaults of ``sweep terrain`` options that ``--quick`` replaces."""
_BUNDLED = {"push": "push_recovery.toml", "terrain": "uneven_terrain.toml"}
_PUSH_GROWABLE = ("config.steps", "config.phases", "config.strategies", "config.directions")


def _choices(text: str, enum_type: type, what: str) -> tuple:
    try:
        return tuple(enum_type(t.strip()) for t in text.split(",") if t.strip())
    except ValueError:
        names = ", ".join(e.value for e in enum_type)
        raise PhasewalkError(f"--{what} {text!r}: each must be one of {names}") from None


def _steps(text: str) -> tuple[int, ...]:
    try:
        steps = tuple(int(t) for t in text.split(",") if t.strip())
    except ValueError:
        steps = ()
    if not steps or min(steps) < 1:
        raise PhasewalkError(f"--steps {text!r}: give step indices k >= 1 (as in the plan "
                             "table), e.g. 3 or 2,3")
    return steps


def _resolve(args: argparse.Namespace, defaults: dict[str, object]) -> None:
    """Fill the options ``--quick`` replaces; refuse them when given with ``--quick``."""
    given = [k for k in defaults if getattr(args, k) is not None]
    if args.quick and given:
        opts = ", ".join("--" + k.replace("_", "-") for k in given)
        raise PhasewalkError(f"--quick is a preset that sets {opts} itself; give either "
                             f"--quick or {opts}")
    for k, v in defaults.items():
        if getattr(args, k) is None:
            setattr(args, k, v)


def _reporter(progress: Callable[[str], None]) -> Callable[[int, int, RunRecord], None]:
    start = time.perf_counter()

    def report(done: int, total: int, record: RunRecord) -> None:
        what = "ok" if record.survived else record.reason
        if len(what) > 120:
            what = what[:117] + "..."
        progress(f"[{done}/{total}] {time.perf_counter() - start:7.1f} s  {record.key}: {what}")

    return report


def push_config(args: argparse.Namespace) -> PushMapConfig:
    """The push map's extent from ``phasewalk sweep push`` arguments (after :func:`_resolve`)."""
    if args.quick:
        return PushMapConfig.quick()
    return PushMapConfig(_steps(args.steps), args.phases,
                         _choices(args.strategies, Strategy, "strategies"),
                         _choices(args.directions, Direction, "directions"), args.max, args.tol)




def _check_workers(args: argparse.Namespace) -> None:
    if args.workers is not None and args.workers < 1:
        raise PhasewalkError(f"--workers {args.workers}: must be >= 1")
    if args.workers is not None and getattr(args, "cluster", None):
        raise PhasewalkError("--workers counts local processes; with --cluster the cluster's "
                             "workers run the jobs: give one or the other")


def _problem(args: argparse.Namespace) -> Problem:
    path = args.problem if args.problem is not None else bundled_problem(_BUNDLED[args.sweep])
    return load_problem(path)


def sweep(args: argparse.Namespace, progress: Callable[[str], None]) -> tuple[str, int]:
    """Run ``phasewalk sweep push`` or ``phasewalk sweep terrain``.

    Returns:
        The report, and the exit status: 0 when every job has a result, 1 when some were
        lost (their worker died; rerunning the same command runs them).

    Raises:
        PhasewalkError: Bad arguments (checked before anything runs), an unplannable base
            problem, an output file that cannot be written, or a results file that holds
            another sweep (naming the setting that differs).
    """
    from phasewalk.robustness.rough_terrain import TerrainConfig

    _check_workers(args)
    cluster = getattr(args, "cluster", None)
    if args.sweep == "push":
        _resolve(args, PUSH_DEFAULTS)
        config = push_config(args)
    else:
        _resolve(args, TERRAIN_DEFAULTS)
        if args.duration is not None and not args.duration > 0:
            raise PhasewalkError(f"--duration {args.duration:g}: must be > 0 [s]")
        config_t = TerrainConfig(4 if args.quick else args.runs, args.seed, args.height,
                                 args.speed_min, args.speed_max, args.replan, args.duration)
    problem = _problem(args)
    t0 = time.perf_counter()
    if args.sweep == "push":
        from phasewalk.robustness.bisection import push_map

        out = Path(args.out or f"runs/push_map_{problem.name}{'_quick' if args.quick else ''}"
                   ".json")
        check_writable(out, "--out")
        check_writable(out.with_suffix(".rrd"), "--out (its .rrd plots)")
        store = RunStore.open(out, {"sweep": "push",
                                    "problem": problem_to_dict(problem.replace(push=None)),
                                    "config": config.to_dict()}, _PUSH_GROWABLE)
        with Pool(args.workers, cluster) as pool:  # a cluster is reached (or not) here
            progress(f"push map of {problem.name}: {len(config.steps) * config.phases} phases "
                     f"x {2 * len(config.directions)} directions x {len(config.strategies)} "
                     f"strategies, bisection to {config.tol:g} m/s; {len(store.records)} "
                     f"probes already in {out}; running on {pool.name}")
            pmap = push_map(problem, config, store=store, pool=pool,
                            progress=_reporter(progress))
        from phasewalk.planner.keyframes import plan
        from phasewalk.robustness.plots import record_push_map
        from phasewalk.robustness.recoverability import compare, comparison_table

        rows = compare(pmap, plan(problem), problem.robustness)
        store.summary = {**pmap.to_dict(), "r_comparison": [r.to_dict() for r in rows]}
        store.save()
        rrd = record_push_map(pmap, out.with_suffix(".rrd"), rows)
        text = [pmap.table()]
        if rows:
            text += ["", comparison_table(rows)]
        text += ["", f"{pmap.simulations} simulations in {time.perf_counter() - t0:.0f} s; "
                 f"results {out}, plots {rrd}"]
        if pmap.lost:
            text.append(f"LOST: {pmap.lost} cells are unfinished because a worker died; run "
                        "the same command again to finish them")
        return "\n".join(text), 1 if pmap.lost else 0
    from phasewalk.robustness.rough_terrain import terrain_sweep

    lo, hi = config_t.speeds(problem)
    tag = "replan" if args.replan else "noreplan"
    out = Path(args.out or f"runs/terrain_{problem.name}_{tag}_seed{args.seed}"
               f"{'_quick' if args.quick else ''}.json")
    check_writable(out, "--out")
    store = RunStore.open(out, {"sweep": "terrain", "problem": problem_to_dict(problem),
                                "config": config_t.to_dict()}, ("config.runs",))
    have = sum(1 for i in range(config_t.runs) if f"run{i:04d}" in store.records)
    workers = min(args.workers or os.cpu_count() or 1, max(config_t.runs - have, 1))
    with Pool(workers, cluster) as pool:
        progress(f"terrain sweep of {problem.name}: {config_t.runs} runs, {have} already in "
                 f"{out}; running on {pool.name}")
        stats, ran = terrain_sweep(problem, config_t, store=store, pool=pool,
                                   progress=_reporter(progress))
    return "\n".join([f"terrain sweep of {problem.name}: heights within ±{args.height:g} m, "
                      f"apex velocities in [{lo:g}, {hi:g}] m/s, re-planning "
                      f"{'on' if args.replan else 'off'}, seed {args.seed}",
                      stats.table(), "",
                      f"{ran} simulations in {time.perf_counter() - t0:.0f} s; results {out} "
                      "(each run's terrain and failure under \"runs\")"]), \
        1 if stats.lost else 0
