"""``phasewalk bench``: each layer's speed beside its baseline, measured in one run."""

from phasewalk.bench.core import Row, Timing, time_call

__all__ = ["Row", "Timing", "time_call"]
