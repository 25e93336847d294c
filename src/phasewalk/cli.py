"""The ``phasewalk`` command: ``plan``, ``sim`` (the main job), ``view``, ``codegen``, ``bench``,
``sweep``.

``phasewalk plan`` prints the nominal plan; for a problem with a ``[push]`` it also prints where
the pushed state falls (B(ε), R or outside) and the re-planned steps.

Any :class:`~phasewalk.exceptions.PhasewalkError` is printed as one line
``phasewalk: error: <message>`` on stderr, with exit status 2.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

from typing import TYPE_CHECKING

from phasewalk.atomic import write_text_atomic
from phasewalk.exceptions import PhasewalkError

if TYPE_CHECKING:
    from phasewalk.planner import Plan
    from phasewalk.problem import Problem

__all__ = ["main"]


_HEAD = (f"{'k':>2} {'stance':<6} {'foot x':>7} {'foot y':>7} {'foot z':>7} {'ω':>6} "
         f"{'ẋ_apex':>7} {'x_sw':>7} {'ẋ_sw':>7} {'y_sw':>7} {'ẏ_sw':>7} {'ζ_k':>7}")


def _rows(result: Plan) -> None:
    print(_HEAD)
    for s in result.steps:
        x, y, _, xd, yd, _ = s.switch_state
        print(f"{s.index:>2} {s.stance.value:<6} {s.foot[0]:7.3f} {s.foot[1]:7.3f} "
              f"{s.foot[2]:7.3f} {s.omega:6.3f} {s.apex_velocity:7.3f} {x:7.3f} {xd:7.3f} "
              f"{y:7.3f} {yd:7.3f} {s.t_end:7.3f}")
    f = result.next_foot
    print(f"landing at ζ_{result.steps[-1].index}: {result.next_stance.value} foot at "
          f"({f[0]:.3f}, {f[1]:.3f}, {f[2]:.3f}) m")


def _plan(args: argparse.Namespace) -> int:
    from phasewalk.planner import plan
    from phasewalk.problem import load_problem

    problem = load_problem(args.file)
    result = plan(problem)
    print(f"{problem.name}: {len(result.steps)} steps, duration {result.duration:.3f} s")
    _rows(result)
    if problem.push is not None:
        _push(problem, result)
    return 0


def _push(problem: Problem, nominal: Plan) -> None:
    """The pushed state's bundle and, when re-planning is on, the re-planned keyframes."""
    from phasewalk.planner import Automaton, pushed_state, replan
    from phasewalk.problem import ReplanStrategy

    t, state = pushed_state(nominal, problem.push)
    c = Automaton.from_plan(nominal, problem.robustness).classify(t, state)
    dv = problem.push.delta_velocity
    print(f"push Δv = ({dv[0]:g}, {dv[1]:g}, {dv[2]:g}) m/s at t = {t:.4f} s, x = {state[0]:.4f} m"
          f" (step {c.step}, {c.mode.value} stance): ẋ = {state[3]:.4f} m/s, "
          f"σ = {c.sigma:.4f} m²/s² vs ε = {problem.robustness.epsilon:g}, ρ = {c.rho:.4f}: "
          f"{c.region.name.lower()} (sagittal {c.sagittal.name.lower()}, "
          f"lateral {c.lateral.name.lower()})")
    r = problem.replanning
    if r.strategy is ReplanStrategy.NONE:
        print("re-planning is off (replanning.strategy = none)")
        return
    result = replan(nominal, problem.planner, r, t, state, step=c.step)
    print(f"re-plan ({r.strategy.value}, H = {r.horizon}): cost {result.cost:.4g}, "
          f"{result.status}, {result.iterations} iterations, {1e3 * result.solve_time:.2f} ms")
    _rows(result.plan)


def _ms(t: float | None) -> str:
    return "-" if t is None else f"{1e3 * t:.3f} ms"


def _bench(args: argparse.Namespace) -> int:
    from phasewalk.bench import run

    rows = run(quick=args.quick)
    cols = ("suite", "figure", "median", "IQR", "baseline", "baseline median", "speed-up",
            "target", "met")
    table = []
    for name, r in rows:
        base = r.baseline_timing.median if r.baseline_timing else None
        table.append((name, r.figure, _ms(r.timing.median), _ms(r.timing.spread),
                      r.baseline or "-", _ms(base),
                      "-" if r.speedup is None else f"{r.speedup:.2f}x", r.target or "-",
                      {None: "-", True: "yes", False: "NO"}[r.met]))
    widths = [max(len(c), *(len(t[i]) for t in table)) for i, c in enumerate(cols)]
    for line in (cols, *table):
        print("  ".join(v.ljust(w) for v, w in zip(line, widths, strict=True)))
    if args.compare:
        _compare(args.compare, rows)
    if args.json:
        data = [{"suite": name, "figure": r.figure, "median_s": r.timing.median,
                 "q1_s": r.timing.q1, "q3_s": r.timing.q3, "repeats": r.timing.repeats,
                 "baseline": r.baseline,
                 "baseline_median_s": r.baseline_timing.median if r.baseline_timing else None,
                 "speedup": r.speedup, "target": r.target, "target_s": r.target_s,
                 "met": r.met} for name, r in rows]
        write_text_atomic(args.json, json.dumps(data, indent=2), "--json")
    return 0


def _compare(path: str, rows: list) -> None:
    """Print each figure's median beside the same figure's in an earlier ``--json`` file."""
    try:
        old = json.loads(Path(path).read_text(encoding="utf-8"))
        before = {(d["suite"], d["figure"], d["baseline"]): d["median_s"] for d in old}
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise PhasewalkError(f"--compare {path}: not a phasewalk bench JSON file ({e})") from None
    print(f"\ncompared with {path} (ratio = now / then; < 1 is faster):")
    for name, r in rows:
        then = before.get((name, r.figure, r.baseline))
        ratio = "new" if not then else f"{r.timing.median / then:.2f}"
        print(f"  {ratio:>6}  {name}: {r.figure} [{r.baseline or '-'}]")


def _codegen(args: argparse.Namespace) -> int:
    from phasewalk.codegen import build
    from phasewalk.problem import load_problem

    problem = load_problem(args.file)
    result = build(problem, args.out, flags=tuple(args.flags.split()))
    print(f"{problem.name}: {len(result.library.functions)} Functions "
          f"({', '.join(result.library.functions)})")
    print(f"generated in {result.generate_seconds:.2f} s, compiled ({args.flags}) in "
          f"{result.compile_seconds:.1f} s: {result.library.library}")
    print(f"standalone: make -C {result.makefile.parent} run  (calls {result.first_solver} "
          f"on the first step)")
    return 0


def _writable(path: Path) -> None:
    """Fail before a long run, not after it, when the recording cannot be written."""
    if path.suffix != ".rrd":
        raise PhasewalkError(f"--out {str(path)!r}: must end in .rrd")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        os.close(fd)
        os.unlink(tmp)
    except OSError as e:
        raise PhasewalkError(f"--out {str(path)!r}: cannot be written ({e.strerror})") from None


def _sim(args: argparse.Namespace) -> int:
    from phasewalk.problem import load_problem
    from phasewalk.recording import record_walk
    from phasewalk.sim.summary import summarize
    from phasewalk.sim.walk import run_walk

    problem = load_problem(args.file)
    if args.engine is not None:
        from phasewalk.problem import EngineKind

        problem = problem.replace(physics=dataclasses.replace(problem.physics,
                                                              engine=EngineKind(args.engine)))
    out = Path(args.out) if args.out else Path("runs") / f"{problem.name}.rrd"
    _writable(out)
    start = time.perf_counter()
    shown = [False]

    def progress(t: float, total: float) -> None:
        if time.perf_counter() - start > 2.0:  # only runs longer than a few seconds
            print(f"\rsimulating: t = {t:6.2f} / {total:.2f} s", end="", file=sys.stderr,
                  flush=True)
            shown[0] = True

    walk = run_walk(problem, replan_on=False if args.no_replan else None, progress=progress)
    if shown[0]:
        print(file=sys.stderr)
    path = record_walk(walk, out)
    print(summarize(walk).table())
    print(f"recording: {path}  (open it with: phasewalk view {path})")
    return 0


def _view(args: argparse.Namespace) -> int:
    path = Path(args.file)
    if not path.is_file() or path.suffix != ".rrd":
        raise PhasewalkError(f"recording {str(path)!r}: not an existing .rrd file")
    viewer = shutil.which("rerun")
    display = (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
               or sys.platform in ("darwin", "win32"))
    if viewer is None or not display:
        why = "no display found" if viewer else "the rerun viewer is not on PATH"
        print(f"{why}: copy {path} to a machine with a display and run `rerun {path.name}` "
              "(pip install rerun-sdk==0.41.*), or here run "
              f"`rerun --web-viewer {path}` and open the printed address in a browser")
        return 0
    subprocess.Popen([viewer, str(path)], start_new_session=True)  # noqa: S603
    print(f"opened {path} in the rerun viewer")
    return 0


def _sweep(args: argparse.Namespace) -> int:
    from phasewalk.robustness.command import sweep

    print(sweep(args, lambda line: print(line, file=sys.stderr, flush=True)))
    return 0


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="phasewalk", description="phase-space biped planning "
                                     "and control")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("plan", help="run Algorithm 1 on a problem file and print its steps")
    p.add_argument("file", help="problem TOML file")
    p.set_defaults(func=_plan)
    s = sub.add_parser("sim", help="the whole loop: plan, Algorithm 2, tracking, re-planning; "
                       "writes a rerun recording and prints the outcome (a walk that falls is "
                       "a result, exit status 0; bad input exits 2)")
    s.add_argument("file", help="problem TOML file")
    s.add_argument("--out", metavar="FILE.rrd", help="recording (default runs/<name>.rrd)")
    s.add_argument("--no-replan", action="store_true", help="turn re-planning off")
    s.add_argument("--engine", choices=("pinocchio", "mujoco"),
                   help="physics engine (default: the problem's physics.engine)")
    s.set_defaults(func=_sim)
    v = sub.add_parser("view", help="open a recording in the rerun viewer")
    v.add_argument("file", help=".rrd recording")
    v.set_defaults(func=_view)
    b = sub.add_parser("bench", help="time each layer beside its baseline")
    b.add_argument("--quick", action="store_true", help="fewer repeats")
    b.add_argument("--json", metavar="FILE", help="also write the rows as JSON")
    b.add_argument("--compare", metavar="OLD", help="print each median's ratio to an earlier "
                   "--json file's")
    b.set_defaults(func=_bench)
    c = sub.add_parser("codegen", help="generate and compile C for a problem's pipeline")
    c.add_argument("file", help="problem TOML file")
    c.add_argument("--out", required=True, metavar="DIR", help="output folder (replaced "
                   "atomically if it holds an earlier codegen build)")
    c.add_argument("--flags", default="-O3", help="C compiler flags (default: -O3)")
    c.set_defaults(func=_codegen)
    w = sub.add_parser("sweep", help="robustness maps: push map, terrain sweep (resumable JSON)")
    ws = w.add_subparsers(dest="sweep", required=True)
    wp = ws.add_parser("push", help="largest survived CoM velocity jump by phase and strategy; "
                       "R's bound beside it")
    wp.add_argument("--problem", default="problems/push_recovery.toml", help="pushed walk")
    wp.add_argument("--steps", default="3", help="step indices k to push in (default 3)")
    wp.add_argument("--phases", type=int, default=8, help="phases per step (default 8)")
    wp.add_argument("--strategies", default="off,keyframe",
                    help="of off,keyframe,com_surface,h1,h2,h3 (default off,keyframe)")
    wp.add_argument("--directions", default="x,y", help="of x,y (default x,y)")
    wp.add_argument("--max", type=float, default=1.0, help="largest jump tried [m/s]")
    wp.add_argument("--tol", type=float, default=0.01, help="bisection resolution [m/s]")
    wp.add_argument("--quick", action="store_true", help="2 phases, x, off, tol 0.05")
    wp.add_argument("--workers", type=int, default=None, help="processes (default all cores)")
    wp.add_argument("--out", metavar="FILE.json", help="results (default runs/push_map_*.json)")
    wp.set_defaults(func=_sweep)
    wt = ws.add_parser("terrain", help="seeded random terrains and keyframe speeds")
    wt.add_argument("--problem", default="problems/uneven_terrain.toml", help="base walk")
    wt.add_argument("--runs", type=int, default=100, help="random walks (default 100)")
    wt.add_argument("--seed", type=int, default=0, help="base seed (default 0)")
    wt.add_argument("--replan", action=argparse.BooleanOptionalAction, default=True,
                    help="re-planning on (default) or off")
    wt.add_argument("--height", type=float, default=0.15, help="heights in ±HEIGHT [m]")
    wt.add_argument("--speed-min", type=float, default=None, help="apex velocity range [m/s] "
                    "(default the problem's)")
    wt.add_argument("--speed-max", type=float, default=None)
    wt.add_argument("--quick", action="store_true", help="4 runs")
    wt.add_argument("--workers", type=int, default=None, help="processes (default all cores)")
    wt.add_argument("--out", metavar="FILE.json", help="results (default runs/terrain_*.json)")
    wt.set_defaults(func=_sweep)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``phasewalk`` console script; returns the exit status."""
    args = _parser().parse_args(argv)
    try:
        return int(args.func(args))
    except PhasewalkError as e:
        message = " ".join(str(e).split())
        print(f"phasewalk: error: {message}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
