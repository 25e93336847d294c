"""``phasewalk sweep push|terrain``: parsed arguments → sweep → report text.

The parser entries live in :mod:`phasewalk.cli`; :func:`sweep` runs the chosen sweep, writes its
JSON (resumable: rerunning the same command continues an interrupted sweep) and returns the
report for the CLI to print. Progress lines go to the ``progress`` callback (stderr in the CLI).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from pathlib import Path

from phasewalk.exceptions import PhasewalkError
from phasewalk.problem import load_problem
from phasewalk.robustness.plots import record_push_map
from phasewalk.robustness.push_map import Direction, PushMapConfig, Strategy, push_map
from phasewalk.robustness.recoverability import compare, comparison_table
from phasewalk.robustness.runs import RunRecord, RunStore
from phasewalk.robustness.terrain_sweep import TerrainConfig, terrain_sweep

__all__ = ["sweep"]


def _choices(text: str, enum_type: type, what: str) -> tuple:
    try:
        return tuple(enum_type(t.strip()) for t in text.split(",") if t.strip())
    except ValueError:
        names = ", ".join(e.value for e in enum_type)
        raise PhasewalkError(f"--{what} {text!r}: each must be one of {names}") from None


def _steps(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(t) for t in text.split(",") if t.strip())
    except ValueError:
        raise PhasewalkError(f"--steps {text!r}: give step indices, e.g. 3 or 2,3") from None


def _reporter(progress: Callable[[str], None]) -> Callable[[int, int, RunRecord], None]:
    start = time.perf_counter()

    def report(done: int, total: int, record: RunRecord) -> None:
        what = "ok" if record.survived else record.reason
        progress(f"[{done}/{total}] {time.perf_counter() - start:7.1f} s  {record.key}: {what}")

    return report


def push_config(args: argparse.Namespace) -> PushMapConfig:
    """The push map's extent from ``phasewalk sweep push`` arguments."""
    if args.quick:
        return PushMapConfig.quick()
    return PushMapConfig(_steps(args.steps), args.phases,
                         _choices(args.strategies, Strategy, "strategies"),
                         _choices(args.directions, Direction, "directions"), args.max, args.tol)


def sweep(args: argparse.Namespace, progress: Callable[[str], None]) -> str:
    """Run ``phasewalk sweep push`` or ``phasewalk sweep terrain``; returns the report.

    Raises:
        PhasewalkError: Bad arguments, an unplannable base problem, or a results file that
            holds another sweep.
    """
    problem = load_problem(args.problem)
    t0 = time.perf_counter()
    if args.sweep == "push":
        config = push_config(args)
        out = Path(args.out or f"runs/push_map_{problem.name}{'_quick' if args.quick else ''}"
                   ".json")
        store = RunStore.open(out, {"sweep": "push", "problem": problem.name,
                                    "config": config.to_dict()})
        pmap = push_map(problem, config, store=store, workers=args.workers,
                        progress=_reporter(progress))
        from phasewalk.planner.keyframes import plan

        rows = compare(pmap, plan(problem), problem.robustness)
        store.summary = {**pmap.to_dict(), "r_comparison": [r.to_dict() for r in rows]}
        store.save()
        rrd = record_push_map(pmap, out.with_suffix(".rrd"), rows)
        text = [pmap.table()]
        if rows:
            text += ["", comparison_table(rows)]
        text += ["", f"{pmap.simulations} simulations in {time.perf_counter() - t0:.0f} s; "
                 f"results {out}, plots {rrd}"]
        return "\n".join(text)
    config_t = TerrainConfig(4 if args.quick else args.runs, args.seed, args.height,
                             args.speed_min, args.speed_max, args.replan)
    tag = "replan" if args.replan else "noreplan"
    out = Path(args.out or f"runs/terrain_{problem.name}_{tag}_seed{args.seed}"
               f"{'_quick' if args.quick else ''}.json")
    store = RunStore.open(out, {"sweep": "terrain", "problem": problem.name,
                                "config": config_t.to_dict()})
    stats, ran = terrain_sweep(problem, config_t, store=store, workers=args.workers,
                               progress=_reporter(progress))
    lo, hi = config_t.speeds(problem)
    return "\n".join([f"terrain sweep of {problem.name}: heights within ±{args.height:g} m, "
                      f"apex velocities in [{lo:g}, {hi:g}] m/s, re-planning "
                      f"{'on' if args.replan else 'off'}, seed {args.seed}",
                      stats.table(), "",
                      f"{ran} simulations in {time.perf_counter() - t0:.0f} s; results {out}"])
