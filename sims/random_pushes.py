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
VARIANTS = ("off", "predicted", "point_foot", "no_sagittal", "sole_veto", "always", "detection",
            "auto", "auto_detection", "best")


def _default_cop_fraction() -> float:
    from phasewalk.sim.candidates import COP_FRACTION
    return COP_FRACTION


DEFAULT_COP_FRACTION = _default_cop_fraction()


def _default_sagittal() -> tuple[float, float]:
    from phasewalk.sim.candidates import SAGITTAL_COP_FRACTION
    return SAGITTAL_COP_FRACTION


DEFAULT_SAGITTAL = _default_sagittal()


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
    from phasewalk.sim import adoption, candidates
    # "point_foot": the default without the sole-pivot candidates (session 5's re-planning);
    # "cop<fx>_<fy>": the default with COP_FRACTION = (fx, fy) (set for every job: the
    # worker processes are reused)
    candidates.COP_FRACTION = ((0.0, 0.0) if variant == "point_foot"
                               else tuple(float(f) for f in variant[3:].split("_"))
                               if variant.startswith("cop") else DEFAULT_COP_FRACTION)
    # "no_sagittal": the default without the sagittal sole candidates (session 6's default)
    candidates.SAGITTAL_COP_FRACTION = ((0.0, 0.0) if variant in ("no_sagittal", "point_foot")
                                        else DEFAULT_SAGITTAL)
    # "best" (calibration): the best candidate, not compared with the plan in effect; the
    # worker process runs other variants too, so the rule is set for every job
    adoption.DEFAULT_RULE = adoption.AdoptionRule(compare=variant != "best",
                                                  sole_joint_margin=variant == "sole_veto")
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
    ev, out = w.result.events, w.result.outcome
    fail = [e for e in ev if e.kind is EventKind.FAILURE]
    return {**push, "variant": variant, "completed": bool(out.completed),
            "reason": out.reason, "failure": failure_class(out.reason) if fail else "",
            "fail_step": fail[0].step if fail else 0,
            "fail_after": out.time - push["time"] if fail else float("nan"),
            "replans": len(w.result.events_of(EventKind.REPLAN)),
            "declined": sum(1 for e in ev if e.data.get("declined", 0.0) == 1.0),
            "replan_failed": [e.text for e in w.result.events_of(EventKind.REPLAN_FAILED)],
            "replan_text": [e.text for e in w.result.events_of(EventKind.REPLAN)],
            "replan_data": [e.data for e in w.result.events_of(EventKind.REPLAN)]}


FAILURE_CLASSES = (("hip roll", "hip-roll joint limit"), ("knee", "knee joint limit"),
                   ("hip pitch", "hip-pitch joint limit"), ("joint limit", "other joint limit"),
                   ("hip too low", "hip too low"), ("trunk", "trunk tilt"),
                   ("tip", "sole tipping (CoP)"), ("pressure", "sole tipping (CoP)"),
                   ("yaws", "foot yaws"), ("slip", "slip (friction)"),
                   ("friction", "slip (friction)"),
                   ("normal force", "foot lifts (normal force)"),
                   ("touchdown", "no touchdown (reach)"), ("solver", "controller QP failure"))


def failure_class(reason: str) -> str:
    """The failure's class (which limit ended the walk) from the simulator's reason."""
    low = reason.lower().replace("_", " ")
    return next((c for key, c in FAILURE_CLASSES if key in low), reason)


def main() -> int:
    """Run the set and print the survival table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="runs/random_pushes.json")
    ap.add_argument("--variants", default=",".join(VARIANTS),
                    help=f"of {','.join(VARIANTS)}, cop<fx>_<fy> (COP_FRACTION)")
    ap.add_argument("--only", default="", help="comma-separated push indices (0-based) to walk")
    args = ap.parse_args()
    variants = [v for v in args.variants.split(",") if v]
    out = Path(args.out)
    old = json.loads(out.read_text(encoding="utf-8")) if out.exists() else []
    done_keys = {(r["time"], r["variant"]) for r in old}
    chosen = pushes(args.n, args.seed)
    if args.only:
        chosen = [chosen[int(i)] for i in args.only.split(",")]
    jobs = [(p, v) for p in chosen for v in variants if (p["time"], v) not in done_keys]
    with ProcessPoolExecutor(args.workers) as ex:
        rows = old + list(ex.map(walk, jobs))
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(rows, indent=1), encoding="utf-8")
    print(f"{args.n} pushes (seed {args.seed}), 0.2-0.6 m/s, any direction, steps 2-6")
    keys = {p["time"] for p in chosen}
    rows = [r for r in rows if r["time"] in keys]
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
    for v in variants:
        print(classify([r for r in rows if r["variant"] == v], v))
    return 0


REASONS = (("pre-impact pose is out of the legs' reach", "pre-impact pose out of the legs' reach"),
           ("does not pass over", "backward: CoM does not pass over the stance foot"),
           ("must be > 0", "backward: CoM does not pass over the stance foot"),
           ("CoM stops", "backward: CoM does not pass over the stance foot"),
           ("wrong side", "a lateral foot on the wrong side of the line"),
           ("Infeasible_Problem", "re-planning NLP infeasible"),
           ("Invalid_Number", "re-planning NLP failed (invalid number)"),
           ("hip_roll", "Algorithm 2: a pose beyond a hip-roll limit"),
           ("hip_pitch", "Algorithm 2: a pose beyond a hip-pitch limit"),
           ("leg length", "Algorithm 2: a pose beyond the leg's reach"),
           ("clearance", "Algorithm 2: swing or sole clearance infeasible"),
           ("torque limit", "declined: references beyond the torque limits"),
           ("within -", "declined: a joint predicted beyond its limit"),
           ("dropped", "dropped: the foot landed before the latency passed"))


def candidate_reasons(row: dict[str, object]) -> dict[str, int]:
    """Why the candidates of a walk's re-plans were not adopted: one reason per candidate
    (the first of :data:`REASONS` its text holds), counted over the walk's events."""
    out: dict[str, int] = {}
    for text in row["replan_failed"]:  # type: ignore[attr-defined]
        body = str(text).split(": ", 1)[-1]
        for part in body.split("; "):
            why = next((what for key, what in REASONS if key in part), None)
            if why is not None:
                out[why] = out.get(why, 0) + 1
    return out


def replan_outcome(row: dict[str, object]) -> str:
    """What re-planning did for one walk: adopted, declined, none found (and the commonest
    reason of its candidates), none."""
    if row["variant"] == "off":
        return "off"
    if row["replans"]:
        return "adopted"
    if row["declined"]:
        return "declined by the adoption check"
    reasons = candidate_reasons(row)
    if reasons:
        return f"none found: {max(reasons, key=lambda k: reasons[k])}"
    return "none found: other" if row["replan_failed"] else "none attempted (inside R)"


def push_kind(row: dict[str, object]) -> str:
    """forward, backward, or lateral towards / away from the stance foot (the larger
    component; odd steps are left stances on the bundled walk)."""
    dx, dy = float(row["dx"]), float(row["dy"])  # type: ignore[arg-type]
    if abs(dx) >= abs(dy):
        return "forward" if dx > 0 else "backward"
    side = 1.0 if int(row["step"]) % 2 else -1.0  # type: ignore[call-overload]
    return "lateral, towards the stance foot" if dy * side > 0 else "lateral, away from it"


def classify(rows: list[dict[str, object]], variant: str) -> str:
    """The failures of one variant: which limit ended the walk, how many steps and seconds
    after the push, and what re-planning did (a markdown table)."""
    bad = [r for r in rows if not r["completed"]]
    lines = [f"\n{variant}: {len(bad)} of {len(rows)} walks fall", "",
             "| failure | walks | push (dominant component) | steps after the push's | "
             "s after the push (min-max) | re-planning |", "|---|---|---|---|---|---|"]
    for cls in sorted({str(r["failure"]) for r in bad}):
        these = [r for r in bad if r["failure"] == cls]
        steps = sorted({int(r["fail_step"]) - int(r["step"]) for r in these})  # type: ignore
        after = [float(r["fail_after"]) for r in these]  # type: ignore[arg-type]
        outcomes: dict[str, int] = {}
        for r in these:
            o = replan_outcome(r)
            outcomes[o] = outcomes.get(o, 0) + 1
        kinds: dict[str, int] = {}
        for r in these:
            kinds[push_kind(r)] = kinds.get(push_kind(r), 0) + 1
        lines.append(f"| {cls} | {len(these)} | "
                     + ", ".join(f"{n}x {k}" for k, n in sorted(kinds.items()))
                     + f" | {', '.join(map(str, steps))} | "
                     f"{min(after):.2f}-{max(after):.2f} | "
                     + "; ".join(f"{n}x {o}" for o, n in sorted(outcomes.items())) + " |")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
