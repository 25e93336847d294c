"""The model benchmark suite runs and reports every figure beside its Pinocchio baseline."""

from __future__ import annotations

from phasewalk.bench.model import suite
from phasewalk.model import available_sources


def test_suite_rows_have_baselines() -> None:
    """suite(quick=True) gives 3 rows per source, each with a positive median and a baseline."""
    rows = suite(quick=True)
    assert len(rows) == 3 * len(available_sources())
    for row in rows:
        assert row.timing.median > 0.0
        assert row.baseline_timing is not None and row.baseline_timing.median > 0.0
        assert row.baseline.startswith("pin.")
