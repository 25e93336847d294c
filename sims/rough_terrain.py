"""Random rough terrains written as a user writes them, walked with the keyframe optimization.

Run i with seed s draws, from ``numpy.random.default_rng([s, i])``, a rise or drop uniform in
[−0.2, 0.2] m from each foothold to the next (heights clipped to ±0.25 m; the first foothold
at 0) and an apex velocity uniform in [0.35, 0.5] m/s per keyframe; everything else is
``problems/push_recovery.toml`` without its push, with the keyframe optimization on and the
swings shaped over the terrain (``trajectory.shaped_swings``)
(footholds 0.3 m apart, desired CoM height 0.49 m, ``enforced`` contact, 2 cm / 0.05 m/s
initial errors, keyframe re-planning). The runs
go through the terrain sweep's machinery (:mod:`phasewalk.robustness.runs`: worker processes,
a resumable JSON file) and its statistics (``terrain_stats``).

    python sims/rough_terrain.py [--runs 50] [--seed 0] [--verbatim] [--out runs/rough.json]
        [--only 3,12] [--set reach_margin=0.03] [--initial-error 0.02,0.05]

``--verbatim`` turns the keyframe optimization off (``planner.optimize_keyframes = false``).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

from phasewalk.problem import InitialError, Problem, load_problem, problem_to_dict
from phasewalk.robustness.pool import execute
from phasewalk.robustness.rough_terrain import terrain_stats
from phasewalk.robustness.runs import RunSpec, RunStore

ROOT = Path(__file__).resolve().parents[1]
RISE = 0.2  # [m] largest rise or drop between consecutive footholds
HEIGHT = 0.25  # [m] terrain heights stay within ±HEIGHT
SPEEDS = (0.35, 0.5)  # [m/s] apex velocities drawn


def rough_problem(base: Problem, seed: int, index: int, optimize: bool,
                  planner: dict[str, float] | None = None) -> Problem:
    """Run ``index``'s terrain and apex velocities (module docstring); ``planner`` overrides
    planner keys."""
    rng = np.random.default_rng([seed, index])
    n = len(base.steps)
    heights = [0.0]
    for _ in range(n - 1):
        heights.append(float(np.clip(heights[-1] + rng.uniform(-RISE, RISE), -HEIGHT, HEIGHT)))
    speeds = rng.uniform(*SPEEDS, n)
    steps = tuple(dataclasses.replace(s, terrain_height=round(h, 4),
                                      apex_velocity=round(float(v), 4), com_height=0.49)
                  for s, h, v in zip(base.steps, heights, speeds, strict=True))
    settings = dataclasses.replace(base.planner, optimize_keyframes=optimize, **(planner or {}))
    return base.replace(name=f"rough{index}", steps=steps, push=None, planner=settings,
                        trajectory=dataclasses.replace(base.trajectory, shaped_swings=True))


def main(argv: list[str] | None = None) -> int:
    """Run (or resume) the sweep and print its statistics."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--verbatim", action="store_true")
    ap.add_argument("--out", default=None)
    ap.add_argument("--only", default=None, help="comma-separated run indices")
    ap.add_argument("--initial-error", default=None, metavar="POS,VEL",
                    help="initial error on every axis [m, m/s] instead of the problem's")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a [planner] key (a number), e.g. --set reach_margin=0.03")
    args = ap.parse_args(argv)
    overrides = {k: float(v) for k, v in (kv.split("=", 1) for kv in args.set)}
    base = load_problem(ROOT / "problems" / "push_recovery.toml")
    if args.initial_error is not None:
        pos, vel = (float(v) for v in args.initial_error.split(","))
        base = base.replace(initial_error=InitialError((pos,) * 3, (vel,) * 3))
    out = args.out or str(ROOT / "runs" / f"rough_{'verbatim' if args.verbatim else 'optimized'}"
                                          f"_s{args.seed}.json")
    store = RunStore.open(out, {"runs": args.runs, "seed": args.seed,
                                "optimize_keyframes": not args.verbatim, "planner": overrides,
                                "initial_error": args.initial_error})
    runs = (range(args.runs) if args.only is None
            else [int(i) for i in args.only.split(",")])
    specs = [RunSpec(f"run{i:04d}", problem_to_dict(rough_problem(base, args.seed, i,
                                                                  not args.verbatim,
                                                                  overrides)),
                     base.base_dir, True, None) for i in runs]
    execute(specs, store)
    stats = terrain_stats([store.records.get(s.key) or store.lost[s.key] for s in specs])
    print(stats.table())
    return 0


if __name__ == "__main__":
    sys.exit(main())
