"""Issue 13's table: the `enforced` scenarios from small initial errors on both engines.

Runs flat_terrain, uneven_terrain and push_recovery (keyframe re-plan, no re-planning,
CoM-surface over two steps) under the Pinocchio and the MuJoCo engine and prints one line per
run: outcome, hip RMS after the first landing, worst foothold error, re-plans (taken effect /
failed, declined or dropped), ticks with the commanded wrench outside the sole, the measured
centre of pressure against the commanded one and the ticks it sat at the sole's edge.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

from phasewalk.problem import ContactModel, EngineKind, ReplanStrategy, load_problem
from phasewalk.sim.scenario import SMALL_INITIAL_ERROR, Variant, variant_problem
from phasewalk.sim.summary import summarize
from phasewalk.sim.walk import run_walk

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"
SMALL = dict(contact=ContactModel.ENFORCED, initial_error=SMALL_INITIAL_ERROR)
RUNS = (("flat_terrain", Variant("enforced_small", **SMALL)),
        ("uneven_terrain", Variant("enforced_small", **SMALL)),
        ("push_recovery", Variant("keyframe", strategy=ReplanStrategy.KEYFRAME, **SMALL)),
        ("push_recovery", Variant("off", strategy=ReplanStrategy.NONE, **SMALL)),
        ("push_recovery", Variant("com_surface_h2", strategy=ReplanStrategy.COM_SURFACE,
                                  horizon=2, **SMALL)))


def main() -> None:
    """Run every scenario on both engines and print the table."""
    for name, variant in RUNS:
        for engine in EngineKind:
            base = load_problem(PROBLEMS / f"{name}.toml")
            problem = variant_problem(base, variant)
            problem = problem.replace(physics=dataclasses.replace(problem.physics, engine=engine))
            s = summarize(run_walk(problem), stability=False)
            feet = max((1e3 * x.foothold_error for x in s.landings), default=float("nan"))
            out = "completes" if s.completed else f"FAILS at {s.end_time:.2f} s ({s.reason})"
            print(f"{name} [{variant.name}] {engine.value}: {out}; hip RMS after T_1 "
                  f"{1e3 * s.rms_settled[0]:.1f} mm; footholds <= {feet:.1f} mm; re-plans "
                  f"{s.replans[0]} (failed {s.replans[1]}); sole exceeded on "
                  f"{s.sole_outside[0]} ticks; measured CoP vs commanded RMS x/y "
                  f"{1e3 * s.cop_gap[0]:.1f}/{1e3 * s.cop_gap[1]:.1f} mm, at the sole's edge "
                  f"on {s.cop_at_edge} ticks", flush=True)


if __name__ == "__main__":
    sys.exit(main())
