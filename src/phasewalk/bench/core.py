"""Timing primitives of ``phasewalk bench``: medians over repeats beside a baseline.

A benchmark suite is a function ``suite(quick: bool) -> list[Row]``; each :class:`Row` is one
figure measured beside its baseline in the same run.
"""

from __future__ import annotations

import gc
import math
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
        p99: 99th percentile [s] (None where not measured).
        max: Largest sample [s] (None where not measured).
    """

    median: float
    q1: float
    q3: float
    repeats: int
    p99: float | None = None
    max: float | None = None

    @classmethod
    def of(cls, samples: list[float]) -> Timing:
        """Median, quartiles, p99 and max of samples [s]."""
        xs = sorted(float(v) for v in samples)
        q = statistics.quantiles(xs, n=4) if len(xs) >= 2 else [xs[0]] * 3
        p99 = xs[min(len(xs) - 1, int(math.ceil(0.99 * len(xs))) - 1)]
        return cls(statistics.median(xs), q[0], q[2], len(xs), p99, xs[-1])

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
        target_p99_s: A bound on the 99th percentile as well [s], or None.
        target_max_s: A bound on the largest sample as well [s], or None.
    """

    figure: str
    timing: Timing
    baseline: str = ""
    baseline_timing: Timing | None = None
    target: str = ""
    target_s: float | None = None
    target_p99_s: float | None = None
    target_max_s: float | None = None

    @property
    def met(self) -> bool | None:
        """Whether the median meets the target (None without a target)."""
        if self.target_s is None:
            return None
        p99 = self.timing.p99 if self.timing.p99 is not None else math.inf
        top = self.timing.max if self.timing.max is not None else math.inf
        return (self.timing.median <= self.target_s
                and (self.target_p99_s is None or p99 <= self.target_p99_s)
                and (self.target_max_s is None or top <= self.target_max_s))

    @property
    def speedup(self) -> float | None:
        """Baseline median over this median (None without a baseline)."""
        if self.baseline_timing is None or self.timing.median == 0:
            return None
        return self.baseline_timing.median / self.timing.median
