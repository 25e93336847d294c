"""``phasewalk bench``: each layer's speed beside its baseline, measured in one run.

:data:`SUITES` lists each layer's suite, ``suite(quick: bool) -> list[Row]``; a layer adds its
own by appending one line here. The ``codegen`` suite compiles its library once per source
(cached under the user's cache folder, see :mod:`phasewalk.bench.codegen`).
"""

from __future__ import annotations

from collections.abc import Callable

from phasewalk.bench import codegen, control, model, planner, replan, trajectory
from phasewalk.bench.core import Row, Timing, time_call

__all__ = ["SUITES", "Row", "Timing", "run", "time_call"]

SUITES: list[tuple[str, Callable[[bool], list[Row]]]] = [
    ("planner", planner.suite),
    ("model", model.suite),
    ("replan", replan.suite),
    ("trajectory", trajectory.suite),
    ("control", control.suite),
    ("codegen", codegen.suite),
]


def run(quick: bool = False) -> list[tuple[str, Row]]:
    """Run every suite in :data:`SUITES`; returns (suite name, row) pairs."""
    return [(name, row) for name, suite in SUITES for row in suite(quick)]
