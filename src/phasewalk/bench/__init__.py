"""``phasewalk bench``: each layer's speed beside its baseline, measured in one run.

:data:`SUITES` lists each layer's suite, ``suite(quick: bool) -> list[Row]``; a layer adds its
own by appending one line here (and, if its first run is slow for a reason the user should
know, one line to :data:`NOTES`). The ``codegen`` suite compiles its library once per source
(cached under the user's cache folder, see :mod:`phasewalk.bench.codegen`).
:mod:`phasewalk.bench.report` formats the rows.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from phasewalk.bench import codegen, control, model, planner, replan, sweep, tick, trajectory
from phasewalk.bench.core import Row, Timing, time_call

__all__ = ["NOTES", "SUITES", "Row", "Timing", "run", "time_call"]

SUITES: list[tuple[str, Callable[[bool], list[Row]]]] = [
    ("planner", planner.suite),
    ("model", model.suite),
    ("replan", replan.suite),
    ("trajectory", trajectory.suite),
    ("control", control.suite),
    ("codegen", codegen.suite),
    ("tick", tick.suite),
    ("sweep", sweep.suite),
]

NOTES: dict[str, str] = {
    "codegen": "the first run compiles its C library at -O3 (~30 s), cached afterwards",
    "tick": "records 0.5 s of the flat walk and compiles the C tick (~1 min first time)",
    "sweep": "starts a local process pool and a local Dask cluster, ~20 s",
}
"""What a suite's progress line adds (why it may take long)."""


def run(quick: bool = False, progress: Callable[[str], None] | None = None,
        only: tuple[str, ...] = ()) -> list[tuple[str, Row]]:
    """Run every suite in :data:`SUITES` (or those named in ``only``).

    Args:
        quick: Fewer repeats.
        progress: Called with one line before each suite and after the last.
        only: Suite names to run; empty for all.

    Returns:
        (suite name, row) pairs.
    """
    chosen = [(n, s) for n, s in SUITES if not only or n in only]
    rows: list[tuple[str, Row]] = []
    start = time.perf_counter()
    for i, (name, suite) in enumerate(chosen, 1):
        if progress is not None:
            note = f" ({NOTES[name]})" if name in NOTES else ""
            progress(f"bench [{i}/{len(chosen)}] {time.perf_counter() - start:6.1f} s  "
                     f"{name}{note}")
        rows += [(name, row) for row in suite(quick)]
    if progress is not None:
        progress(f"bench done in {time.perf_counter() - start:.1f} s")
    return rows
