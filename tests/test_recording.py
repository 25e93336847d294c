"""The rerun recording of a walk (recording.py) reads back with the expected content."""

from __future__ import annotations

from pathlib import Path

import pytest
import rerun as rr

from phasewalk.exceptions import PhasewalkError
from phasewalk.problem import load_problem
from phasewalk.recording import INPUT_NAMES, OUTPUT_NAMES, record_walk
from phasewalk.sim.walk import run_walk

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"


@pytest.fixture(scope="module")
def short_walk():
    """The first 0.8 s of the flat walk (one touchdown)."""
    return run_walk(load_problem(PROBLEMS / "flat_terrain.toml"), duration=0.8)


def _summary(path: Path) -> dict[str, str]:
    store = rr.chunk.RrdReader(str(path)).store()
    rows = {}
    for line in store.summary().splitlines():
        entity, _, rest = line.partition(" ")
        rows[entity] = rest
    return rows


def test_recording_holds_entities_with_one_sample_per_tick(short_walk, tmp_path: Path) -> None:
    """Every time series is on sim_time with as many rows as control ticks; scene is static."""
    path = record_walk(short_walk, tmp_path / "walk.rrd")
    rows = _summary(path)
    ticks = len(short_walk.result.t)
    series = ([f"/errors/{n}" for n in OUTPUT_NAMES] + [f"/torques/{n}" for n in INPUT_NAMES]
              + ["/world/com/actual", "/world/robot", "/phase/sagittal/actual",
                 "/phase/lateral/actual", "/solver/time", "/contact/force/z"])
    for entity in series:
        assert f"rows={ticks} " in rows[entity] and "sim_time" in rows[entity], entity
    for entity in ("/world/terrain", "/world/footholds", "/world/com/nominal",
                   "/phase/sagittal/nominal", "/phase/sagittal/bundles"):
        assert "static=True" in rows[entity], entity
    assert "/events" in rows and not list(tmp_path.glob(".*.tmp"))


def test_unwritable_recording_path_is_a_clear_error(short_walk, tmp_path: Path) -> None:
    """A path under a file gives a PhasewalkError naming it and leaves nothing behind."""
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(PhasewalkError, match="cannot be written"):
        record_walk(short_walk, blocker / "walk.rrd")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]
