"""The ``phasewalk`` command: ``plan``, ``sim`` (the main job), ``view``, ``codegen``, ``bench``,
``sweep``.

``phasewalk plan`` prints the nominal plan; for a problem with a ``[push]`` it also prints where
the pushed state falls (B(ε), R or outside) and the re-planned steps
(:mod:`phasewalk.plan_command`).

Exit status: 0 when the command did what was asked; 2 for bad input (any
:class:`~phasewalk.exceptions.PhasewalkError`, printed as one line ``phasewalk: error:
<message>`` on stderr), reported before any long work starts; 1 when the command ran but did
not achieve its purpose: ``view`` opened no viewer, ``bench --check`` found a missed target,
a sweep lost jobs to dead workers. A walk that falls in ``sim`` is a result (status 0).
Commands that can take longer than 2 s print progress on stderr from their start.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import shutil
import subprocess
import sys
import textwrap
import time
from collections.abc import Sequence
from pathlib import Path

from phasewalk.atomic import check_writable, write_text_atomic
from phasewalk.exceptions import PhasewalkError

__all__ = ["main"]


def _plan(args: argparse.Namespace) -> int:
    from phasewalk.plan_command import plan_report

    for line in plan_report(args):
        print(line)
    return 0


def _say(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


class _Status:
    """One live status line on a terminal's stderr, rewritten in place ("\\r"), erased before
    an error so that the error stays one line; elsewhere (a log, a pipe) nothing until the work
    has run ``quiet`` seconds, then one line every ``every`` seconds.

    Args:
        tty: Whether stderr is a terminal.
        quiet: Seconds before a non-terminal gets its first line.
        every: Seconds between lines on a non-terminal.
    """

    __slots__ = ("_last", "_start", "every", "live", "quiet", "tty")

    def __init__(self, tty: bool, quiet: float = 2.0, every: float = 2.0) -> None:
        self.tty, self.quiet, self.every = tty, quiet, every
        self.live = False
        self._start = time.perf_counter()
        self._last = -math.inf

    def show(self, text: str) -> None:
        """Show ``text`` as the current state."""
        now = time.perf_counter() - self._start
        if self.tty:
            print(f"\r{text} ({now:.0f} s)\033[K", end="", file=sys.stderr, flush=True)
            self.live = True
        elif now >= self.quiet and now - self._last >= self.every:
            self._last = now
            _say(f"{text} ({now:.0f} s)")

    def end(self) -> None:
        """Keep the last state on screen and move to a new line."""
        if self.live:
            print(file=sys.stderr, flush=True)
            self.live = False

    def erase(self) -> None:
        """Remove the live line (before an error message)."""
        if self.live:
            print("\r\033[K", end="", file=sys.stderr, flush=True)
            self.live = False


def _tty() -> bool:
    return sys.stderr.isatty()


def _bench(args: argparse.Namespace) -> int:
    from phasewalk.bench import SUITES, run
    from phasewalk.bench.report import compare_lines, load_previous, missed, table, to_json

    known = [n for n, _ in SUITES]
    only = tuple(t.strip() for t in (args.only or "").split(",") if t.strip())
    unknown = [n for n in only if n not in known]
    if unknown:
        raise PhasewalkError(f"--only {args.only!r}: {', '.join(unknown)} is not a suite "
                             f"(suites: {', '.join(known)})")
    before = load_previous(args.compare) if args.compare else None  # checked before the run
    if args.json:
        check_writable(Path(args.json), "--json")
    rows = run(quick=args.quick, progress=_say, only=only)
    print(table(rows))
    if before is not None:
        print()
        print("\n".join(compare_lines(args.compare, before, rows)))
    if args.json:
        write_text_atomic(args.json, to_json(rows), "--json")
    bad = missed(rows)
    if bad:
        print(f"\n{len(bad)} of {sum(1 for _, r in rows if r.target_s is not None)} targets "
              "missed:\n" + "\n".join(textwrap.fill(b, 100, initial_indent="  ",
                                                     subsequent_indent="    ") for b in bad))
    return 1 if bad and args.check else 0


def _codegen(args: argparse.Namespace) -> int:
    from phasewalk.codegen import build
    from phasewalk.problem import load_problem

    problem = load_problem(args.file)
    start = time.perf_counter()

    def progress(line: str) -> None:
        _say(f"codegen {time.perf_counter() - start:6.1f} s  {line}")

    result = build(problem, args.out, flags=tuple(args.flags.split()), progress=progress)
    print(f"{problem.name}: {len(result.library.functions)} Functions "
          f"({', '.join(result.library.functions)})")
    print(f"generated in {result.generate_seconds:.2f} s, compiled ({args.flags}) in "
          f"{result.compile_seconds:.1f} s: {result.library.library}")
    print(f"standalone: make -C {result.makefile.parent} run  (calls {result.first_solver} "
          "on the first step, prints its labelled solution and KKT status; exit status 2 when "
          "the status is KKT_violated)")
    return 0


def _writable(path: Path) -> None:
    """Fail before a long run, not after it, when the recording cannot be written."""
    if path.suffix != ".rrd":
        raise PhasewalkError(f"--out {str(path)!r}: must end in .rrd")
    check_writable(path, "--out")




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
    status = args.status
    status.show(f"sim {problem.name}: planning, Algorithm 2 for every step")

    def progress(t: float, total: float) -> None:
        status.show(f"sim {problem.name}: simulating, t = {t:6.2f} / {total:.2f} s")

    walk = run_walk(problem, replan_on=False if args.no_replan else None, progress=progress)
    status.show(f"sim {problem.name}: writing the recording {out}")
    path = record_walk(walk, out)
    status.end()
    print(summarize(walk).table())
    print(f"recording: {path}  (open it with: phasewalk view {path})")
    return 0


_RRD_MAGIC = (b"RRF0", b"RRF1", b"RRF2")
"""First four bytes of a rerun recording (encoding versions 0-2)."""


def _view(args: argparse.Namespace) -> int:
    path = Path(args.file)
    if not path.is_file() or path.suffix != ".rrd":
        raise PhasewalkError(f"recording {str(path)!r}: not an existing .rrd file")
    try:
        with path.open("rb") as f:
            head = f.read(4)
    except OSError as e:
        raise PhasewalkError(f"recording {str(path)!r}: cannot be read ({e.strerror})") from None
    if head not in _RRD_MAGIC:
        raise PhasewalkError(f"recording {str(path)!r}: not a rerun recording (it starts with "
                             f"{head!r}, a recording with RRF0/RRF1/RRF2)")
    viewer = shutil.which("rerun")
    display = (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
               or sys.platform in ("darwin", "win32"))
    if viewer is None or not display:
        why = "no display found" if viewer else "the rerun viewer is not on PATH"
        _say(f"phasewalk view: no viewer opened ({why}). Copy {path} to a machine with a "
             f"display and run `rerun {path.name}` (pip install rerun-sdk==0.41.*), or here "
             f"run `rerun --web-viewer {path}` and open the printed address in a browser")
        return 1
    proc = subprocess.Popen([viewer, str(path)], start_new_session=True)  # noqa: S603
    try:
        code = proc.wait(timeout=2.0)  # a viewer that cannot start exits at once
    except subprocess.TimeoutExpired:
        print(f"opened {path} in the rerun viewer (process {proc.pid})")
        return 0
    _say(f"phasewalk view: the rerun viewer exited at once with status {code}; no viewer "
         "opened")
    return 1


def _sweep(args: argparse.Namespace) -> int:
    from phasewalk.robustness.command import sweep

    text, status = sweep(args, _say)
    print(text)
    return status


def _parser() -> argparse.ArgumentParser:
    from phasewalk import __version__

    parser = argparse.ArgumentParser(prog="phasewalk", description="phase-space biped planning "
                                     "and control")
    parser.add_argument("--version", action="version", version=f"phasewalk {__version__}")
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
    v = sub.add_parser("view", help="open a recording in the rerun viewer (exit status 1 when "
                       "no viewer could be opened, with how to open it elsewhere)")
    v.add_argument("file", help=".rrd recording")
    v.set_defaults(func=_view)
    b = sub.add_parser("bench", help="time each layer beside its baseline")
    b.add_argument("--quick", action="store_true", help="fewer repeats")
    b.add_argument("--json", metavar="FILE", help="also write the rows as JSON")
    b.add_argument("--compare", metavar="OLD", help="print each median's ratio to an earlier "
                   "--json file's")
    b.add_argument("--check", action="store_true", help="exit with status 1 when a row misses "
                   "its target (without it a missed target is reported, status 0)")
    b.add_argument("--only", metavar="SUITES", help="comma-separated suites to run (planner, "
                   "model, replan, trajectory, control, codegen, tick, sweep)")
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
    wp.add_argument("--problem", help="pushed walk (default: the bundled push_recovery.toml)")
    wp.add_argument("--steps", help="step indices k to push in (default 3)")
    wp.add_argument("--phases", type=int, help="phases per step (default 8)")
    wp.add_argument("--strategies",
                    help="of off,keyframe,com_surface,h1,h2,h3 (default off,keyframe)")
    wp.add_argument("--directions", help="of x,y (default x,y)")
    wp.add_argument("--max", type=float, help="largest jump tried [m/s] (default 1)")
    wp.add_argument("--tol", type=float, help="bisection resolution [m/s] (default 0.01)")
    wp.add_argument("--quick", action="store_true", help="preset: step 3, 2 phases, x, off, "
                    "tol 0.05 (refuses the options it sets)")
    wp.add_argument("--workers", type=int, default=None, help="local processes (default all "
                    "cores)")
    wp.add_argument("--cluster", metavar="ADDRESS", help="run the jobs on an existing Dask "
                    "cluster, e.g. tcp://host:8786 (pip install 'phasewalk[cluster]')")
    wp.add_argument("--out", metavar="FILE.json", help="results (default runs/push_map_*.json)")
    wp.set_defaults(func=_sweep)
    wt = ws.add_parser("terrain", help="seeded random terrains and keyframe speeds")
    wt.add_argument("--problem", help="base walk (default: the bundled uneven_terrain.toml)")
    wt.add_argument("--runs", type=int, help="random walks (default 100; a finished sweep "
                    "grows when rerun with more)")
    wt.add_argument("--seed", type=int, default=0, help="base seed (default 0)")
    wt.add_argument("--replan", action=argparse.BooleanOptionalAction, default=True,
                    help="re-planning on (default) or off")
    wt.add_argument("--height", type=float, default=0.15, help="heights in ±HEIGHT [m]")
    wt.add_argument("--speed-min", type=float, default=None, help="apex velocity range [m/s] "
                    "(default the problem's)")
    wt.add_argument("--speed-max", type=float, default=None)
    wt.add_argument("--duration", type=float, default=None, help="simulated time per run [s] "
                    "(default: to the last landing)")
    wt.add_argument("--quick", action="store_true", help="preset: 4 runs (refuses --runs)")
    wt.add_argument("--workers", type=int, default=None, help="local processes (default all "
                    "cores)")
    wt.add_argument("--cluster", metavar="ADDRESS", help="run the jobs on an existing Dask "
                    "cluster, e.g. tcp://host:8786 (pip install 'phasewalk[cluster]')")
    wt.add_argument("--out", metavar="FILE.json", help="results (default runs/terrain_*.json)")
    wt.set_defaults(func=_sweep)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``phasewalk`` console script; returns the exit status."""
    args = _parser().parse_args(argv)
    args.status = _Status(_tty())
    try:
        return int(args.func(args))
    except PhasewalkError as e:
        args.status.erase()
        message = " ".join(str(e).split())
        print(f"phasewalk: error: {message}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
