"""A seeded set of random pushes: survival with and without re-planning (issue 21).

Each push is a horizontal CoM velocity jump of 0.2–0.6 m/s in a uniformly random direction, at
a uniformly random instant of steps 2–6 of ``problems/push_recovery.toml`` (uneven terrain, real
``enforced`` foot, small initial errors), with its own push replaced. Every push is walked with
re-planning off (``off``), with keyframe re-planning adopted only when predicted better (the
default, ``replanning.adoption = "predicted"``: ``predicted``), with every re-plan adopted
(``always``), re-planning at every detected disturbance rather than only outside R
(``detection``), and with the strategy chosen by the prediction (``auto``, ``auto_detection``),
at the problem's default latency. Survival = all steps walked. Results of earlier variants are
kept (``--out`` is merged by push and variant).

    python sims/random_pushes.py [--n 50] [--seed 0] [--workers 2] [--out runs/random_pushes.json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

PROBLEM = Path(__file__).resolve().parents[1] / "problems" / "push_recovery.toml"
VARIANTS = ("off", "predicted", "always", "detection", "auto", "auto_detection")


def pushes(n: int, seed: int) -> list[dict[str, float]]:
    """The seeded push set: step, time [s], Δv (x, y) [m/s]."""
    from phasewalk.planner import plan
    from phasewalk.problem import load_problem

    p = plan(load_problem(PROBLEM))
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        k = int(rng.integers(2, 7))
        s = next(st for st in p.steps if st.index == k)
        t = s.t_start + float(rng.uniform(0.05, 0.95)) * s.duration
        angle, mag = float(rng.uniform(0.0, 2 * np.pi)), float(rng.uniform(0.2, 0.6))
        out.append({"step": k, "time": t, "dx": mag * np.cos(angle), "dy": mag * np.sin(angle)})
    return out


def walk(job: tuple[dict[str, float], str]) -> dict[str, object]:
    """One push under one variant."""
    from phasewalk.problem import Adoption, Push, ReplanStrategy, ReplanTrigger, load_problem
    from phasewalk.sim.result import EventKind
    from phasewalk.sim.walk import run_walk

    push, variant = job
    pr = load_problem(PROBLEM)
    pr = pr.replace(push=Push((push["dx"], push["dy"], 0.0), at_time=push["time"]))
    if variant == "always":
        pr = pr.replace(replanning=dataclasses.replace(pr.replanning, adoption=Adoption.ALWAYS))
    if variant in ("detection", "auto_detection"):
        pr = pr.replace(replanning=dataclasses.replace(pr.replanning,
                                                       trigger=ReplanTrigger.DETECTION))
    if variant in ("auto", "auto_detection"):
        pr = pr.replace(replanning=dataclasses.replace(pr.replanning,
                                                       strategy=ReplanStrategy.AUTO))
    w = run_walk(pr, replan_on=variant != "off")
    ev = w.result.events
    return {**push, "variant": variant, "completed": bool(w.result.outcome.completed),
            "reason": w.result.outcome.reason,
            "replans": len(w.result.events_of(EventKind.REPLAN)),
            "declined": sum(1 for e in ev if e.data.get("declined", 0.0) == 1.0)}


def main() -> int:
    """Run the set and print the survival table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="runs/random_pushes.json")
    ap.add_argument("--variants", default=",".join(VARIANTS), help="of off,predicted,always")
    args = ap.parse_args()
    variants = [v for v in args.variants.split(",") if v]
    out = Path(args.out)
    old = json.loads(out.read_text(encoding="utf-8")) if out.exists() else []
    done_keys = {(r["time"], r["variant"]) for r in old}
    jobs = [(p, v) for p in pushes(args.n, args.seed) for v in variants
            if (p["time"], v) not in done_keys]
    with ProcessPoolExecutor(args.workers) as ex:
        rows = old + list(ex.map(walk, jobs))
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(rows, indent=1), encoding="utf-8")
    print(f"{args.n} pushes (seed {args.seed}), 0.2-0.6 m/s, any direction, steps 2-6")
    for v in variants:
        done = [r for r in rows if r["variant"] == v]
        ok = sum(r["completed"] for r in done)
        print(f"{v:>10}: {ok}/{len(done)} survive ({100 * ok / len(done):.0f} %)")
    by = {(r["time"], r["variant"]): r["completed"] for r in rows}
    for v in (x for x in variants if x != "off" and "off" in variants):
        worse = [r for r in rows if r["variant"] == v and by[(r["time"], "off")]
                 and not r["completed"]]
        better = [r for r in rows if r["variant"] == v and not by[(r["time"], "off")]
                  and r["completed"]]
        print(f"{v} vs off: {len(better)} survived only with re-planning, {len(worse)} only "
              "without")
    return 0


if __name__ == "__main__":
    sys.exit(main())
