"""Timing primitives of ``phasewalk bench``: medians over repeats beside a baseline.

A benchmark suite is a function ``suite(quick: bool) -> list[Row]``; each :class:`Row` is one
figure measured beside its baseline in the same run.
"""

from __future__ import annotations

import gc
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass

__all__ = ["Row", "Timing", "time_call"]


@dataclass(frozen=True, slots=True)
class Timing:
    """Wall-clock statistics of one callable.

    Attributes:
        median: Median time of one call [s].
        q1: First quartile [s].
        q3: Third quartile [s].
        repeats: Number of timed repeats.
    """

    median: float
    q1: float
    q3: float
    repeats: int

    @property
    def spread(self) -> float:
        """Inter-quartile range [s]."""
        return self.q3 - self.q1


def time_call(fn: Callable[[], object], repeats: int = 30, number: int = 1,
              warmup: int = 2) -> Timing:
    """Time ``fn`` ``repeats`` times (each the mean of ``number`` calls).

    Args:
        fn: The callable, taking no arguments.
        repeats: Timed repeats whose median is reported.
        number: Calls per repeat (for very short calls).
        warmup: Untimed calls first.
    """
    for _ in range(warmup):
        fn()
    samples = []
    enabled = gc.isenabled()
    gc.disable()
    try:
        for _ in range(repeats):
            t0 = time.perf_counter()
            for _ in range(number):
                fn()
            samples.append((time.perf_counter() - t0) / number)
    finally:
        if enabled:
            gc.enable()
    if len(samples) >= 2:
        q = statistics.quantiles(samples, n=4)
        q1, q3 = q[0], q[2]
    else:
        q1 = q3 = samples[0]
    return Timing(statistics.median(samples), q1, q3, repeats)


@dataclass(frozen=True, slots=True)
class Row:
    """One benchmark figure beside its baseline, measured in the same run.

    Attributes:
        figure: What is measured, e.g. ``"Algorithm 1, 8-step uneven plan"``.
        timing: Its timing.
        baseline: What it is compared with (empty when there is none).
        baseline_timing: The baseline's timing, or None.
        target: The target in words, e.g. ``"< 50 ms"`` (empty when there is none).
        target_s: The target as a bound on the median [s], or None.
    """

    figure: str
    timing: Timing
    baseline: str = ""
    baseline_timing: Timing | None = None
    target: str = ""
    target_s: float | None = None

    @property
    def met(self) -> bool | None:
        """Whether the median meets the target (None without a target)."""
        return None if self.target_s is None else self.timing.median <= self.target_s

    @property
    def speedup(self) -> float | None:
        """Baseline median over this median (None without a baseline)."""
        if self.baseline_timing is None or self.timing.median == 0:
            return None
        return self.baseline_timing.median / self.timing.median
