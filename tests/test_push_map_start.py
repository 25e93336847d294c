"""The started bisection of the push map (robustness/push_map.py) on synthetic survival."""

from __future__ import annotations

import pytest

from phasewalk.robustness.bisection import _Bisection
from phasewalk.robustness.push_cells import Direction, Strategy
from phasewalk.robustness.runs import RunRecord


def _run(limit: int, start: int | None, top: int = 100) -> tuple[int, int | None, int]:
    """(lo, hi, probes) of a bisection against 'survives iff m <= limit'."""
    c = _Bisection(3, 0.5, 0.6, Direction.X, 1, Strategy.KEYFRAME, top, start=start)
    n = 0
    while c.probe is not None:
        m = c.probe
        assert 0 < m <= top
        c.update(RunRecord(f"k{m}", m <= limit, "", 1.0, 3), 0.01)
        n += 1
        assert n < 40
    return c.lo, c.hi, n


@pytest.mark.parametrize("limit", [0, 1, 7, 36, 37, 38, 60, 99, 100])
@pytest.mark.parametrize("start", [None, 1, 20, 37, 38, 99, 100])
def test_started_bisection_finds_the_same_boundary(limit: int, start: int | None):
    lo, hi, _ = _run(limit, start)
    assert lo == limit
    assert hi == (None if limit == 100 else limit + 1)


def test_a_cell_as_good_as_its_start_costs_two_probes():
    assert _run(37, 37)[2] == 2
    assert _run(36, 37)[2] == 2  # one grid step worse
    assert _run(37, None)[2] == 7  # the plain bisection from max: 100, 50, 25, 37, 43, 40, 38
