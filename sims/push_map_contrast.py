"""The push map with re-planning against re-planning off, by a started bisection (issue 21).

The off map is ``phasewalk sweep push --strategies off`` (its JSON, resumed if unfinished);
the re-planning map bisects every cell starting at the off map's limit of that cell
(``push_map(..., start=...)``, robustness/push_map.py): a cell as good as off costs two
simulations, and "at least as good within one grid step" and "better by how much" are exact
on the grid. Prints both maps side by side and the comparison.

    python sims/push_map_contrast.py [--off runs/push_map.json] [--out runs/push_map_kf.json]
        [--strategy keyframe] [--phases 8] [--tol 0.01] [--directions x,y] [--workers 1]
        [--trigger detection]

A map started with fewer directions grows when run again with more (finished probes kept).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from phasewalk.problem import ReplanTrigger, load_problem, problem_to_dict
from phasewalk.robustness import Direction, PushMap, PushMapConfig, Strategy, push_map
from phasewalk.robustness.command import _PUSH_GROWABLE
from phasewalk.robustness.runs import RunStore

PROBLEM = Path(__file__).resolve().parents[1] / "problems" / "push_recovery.toml"


def main() -> int:
    """Run (or resume) the started map and print the comparison."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--off", default="runs/push_map.json")
    ap.add_argument("--out", default="runs/push_map_kf.json")
    ap.add_argument("--strategy", default="keyframe")
    ap.add_argument("--phases", type=int, default=8)
    ap.add_argument("--tol", type=float, default=0.01)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--directions", default="x,y", help="of x,y")
    ap.add_argument("--trigger", default="", help="replanning.trigger of the re-planning map "
                    "(default the problem's)")
    args = ap.parse_args()
    problem = load_problem(PROBLEM)
    dirs = tuple(Direction(d) for d in args.directions.split(",") if d)
    off_cfg = PushMapConfig(steps=(3,), phases=args.phases, strategies=(Strategy.OFF,),
                            directions=dirs, max_speed=1.0, tol=args.tol)
    meta = {"sweep": "push", "problem": problem_to_dict(problem.replace(push=None)),
            "config": off_cfg.to_dict()}
    off_store = RunStore.open(args.off, meta, _PUSH_GROWABLE)
    off = push_map(problem, off_cfg, store=off_store, workers=args.workers)
    off = PushMap(off.problem, off_cfg, tuple(c for c in off.cells if c.direction in dirs),
                  off.simulations)
    st = Strategy(args.strategy)
    if args.trigger:  # the re-planning map's only (the off map does not re-plan)
        problem = problem.replace(replanning=dataclasses.replace(
            problem.replanning, trigger=ReplanTrigger(args.trigger)))
    cfg = PushMapConfig(steps=(3,), phases=args.phases, strategies=(st,), directions=dirs,
                        max_speed=1.0, tol=args.tol)
    meta_kf = {"sweep": "push-started", "problem": problem_to_dict(problem.replace(push=None)),
               "config": cfg.to_dict(), "start": args.off}
    store = RunStore.open(args.out, meta_kf, _PUSH_GROWABLE)
    on = push_map(problem, cfg, store=store, workers=args.workers, start=off,
                  progress=lambda d, n, r: print(f"[{d}/{n}] {r.key}: "
                                                 f"{r.reason or 'ok'}", file=sys.stderr))
    both = PushMap(problem.name, PushMapConfig(steps=(3,), phases=args.phases,
                                               strategies=(Strategy.OFF, st), directions=dirs,
                                               max_speed=1.0, tol=args.tol),
                   off.cells + on.cells)
    print(both.table())
    pairs = [(c, off.cell(c.step, c.phase, c.direction, c.sign, Strategy.OFF)) for c in on.cells]
    tol = args.tol + 1e-9
    worse = [(c, o) for c, o in pairs if c.limit < o.limit - tol]
    within = [(c, o) for c, o in pairs if o.limit - tol <= c.limit < o.limit - 1e-9]
    gain = [(c, o) for c, o in pairs if c.limit >= o.limit + 0.1 - 1e-9]
    better = [(c, o) for c, o in pairs if c.limit > o.limit + 1e-9]
    print(f"\n{st.value} vs off over {len(pairs)} cells: better in {len(better)}, by >= 0.1 m/s "
          f"in {len(gain)}; one grid step ({args.tol:g} m/s) worse in {len(within)}; worse by "
          f"more in {len(worse)}; simulations {on.simulations}")
    for c, o in worse + within + better:
        print(f"  phase {c.phase:.3f} {'+' if c.sign > 0 else '-'}{c.direction.value}: "
              f"off {o.limit:.2f}, {st.value} {c.limit:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
