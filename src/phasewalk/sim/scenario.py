"""Scenarios: one problem run in several variants, each recorded and summarized.

The scripts in ``sims/`` are tables of :class:`Variant` handed to :func:`run_scenario`.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from phasewalk.problem import (
    ContactModel,
    InitialError,
    Problem,
    ReplanStrategy,
    load_problem,
)
from phasewalk.recording import record_walk
from phasewalk.sim.summary import Summary, summarize
from phasewalk.sim.walk import Walk, run_walk

__all__ = ["CONTACT_VARIANTS", "SMALL_INITIAL_ERROR", "Variant", "run_scenario",
           "variant_problem"]

_LOG = logging.getLogger(__name__)

SMALL_INITIAL_ERROR = InitialError((-0.02, -0.02, -0.02), (-0.05, -0.05, -0.05))
"""The small initial errors (≤ 2 cm, ≤ 0.05 m/s) used with a real (``enforced``) foot."""


@dataclass(frozen=True, slots=True)
class Variant:
    """One way to run a scenario's problem.

    Attributes:
        name: Suffix of the recording's file name.
        contact: Contact model, or None to keep the problem's.
        strategy: Re-planning strategy, or None to keep the problem's; ``NONE`` turns
            re-planning off.
        initial_error: Initial error, or None to keep the problem's.
        horizon: Re-planning horizon H, or None to keep the problem's.
        extra: Other top-level replacements of the problem.
    """

    name: str
    contact: ContactModel | None = None
    strategy: ReplanStrategy | None = None
    initial_error: InitialError | None = None
    horizon: int | None = None
    extra: dict[str, Any] = field(default_factory=dict)


CONTACT_VARIANTS = (
    Variant("assumed", contact=ContactModel.ASSUMED),
    Variant("enforced", contact=ContactModel.ENFORCED),
    Variant("enforced_small", contact=ContactModel.ENFORCED, initial_error=SMALL_INITIAL_ERROR),
)
"""The paper's Assumption 2 and a real foot, from the problem's initial errors, and a real foot
from :data:`SMALL_INITIAL_ERROR` (the variants of the flat and uneven scenarios)."""


def variant_problem(problem: Problem, variant: Variant) -> Problem:
    """The problem with a variant's replacements."""
    changes: dict[str, Any] = dict(variant.extra)
    if variant.contact is not None:
        changes["control"] = dataclasses.replace(problem.control, contact_model=variant.contact)
    replanning = changes.get("replanning", problem.replanning)
    if variant.strategy is not None:
        if variant.strategy is ReplanStrategy.NONE:
            changes["simulation"] = dataclasses.replace(problem.simulation, replan=False)
        else:
            replanning = dataclasses.replace(replanning, strategy=variant.strategy)
    if variant.horizon is not None:
        replanning = dataclasses.replace(replanning, horizon=variant.horizon)
    if replanning is not problem.replanning:
        changes["replanning"] = replanning
    if variant.initial_error is not None:
        changes["initial_error"] = variant.initial_error
    return problem.replace(**changes) if changes else problem


def run_scenario(problem_file: str | Path, variants: Sequence[Variant],
                 out_dir: str | Path = "runs",
                 report: Callable[[str], None] | None = None) -> list[tuple[Walk, Summary, Path]]:
    """Run, record (``<out_dir>/<problem name>_<variant>.rrd``) and summarize each variant.

    Args:
        problem_file: The problem TOML file.
        variants: The variants.
        out_dir: Folder of the recordings.
        report: Called with each summary table (e.g. ``print``).
    """
    base = load_problem(problem_file)
    results = []
    for v in variants:
        problem = variant_problem(base, v)
        walk = run_walk(problem)
        path = record_walk(walk, Path(out_dir) / f"{base.name}_{v.name}.rrd")
        summary = summarize(walk)
        results.append((walk, summary, path))
        if report is not None:
            report(f"--- {base.name} [{v.name}] -> {path}\n{summary.table()}\n")
    return results
