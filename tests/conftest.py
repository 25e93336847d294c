"""Shared fixtures: the bundled problem files and their plans."""

from __future__ import annotations

from pathlib import Path

import pytest

from phasewalk.planner import Plan, plan
from phasewalk.problem import Problem, load_problem

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"


@pytest.fixture(scope="session")
def problems_dir() -> Path:
    """The repository's problems/ folder."""
    return PROBLEMS


@pytest.fixture(scope="session")
def flat_problem() -> Problem:
    """problems/flat_terrain.toml."""
    return load_problem(PROBLEMS / "flat_terrain.toml")


@pytest.fixture(scope="session")
def uneven_problem() -> Problem:
    """problems/uneven_terrain.toml (Section 7.2 terrain)."""
    return load_problem(PROBLEMS / "uneven_terrain.toml")


@pytest.fixture(scope="session", params=["flat_terrain", "uneven_terrain"])
def any_plan(request: pytest.FixtureRequest) -> Plan:
    """The nominal plan of each bundled problem."""
    return plan(load_problem(PROBLEMS / f"{request.param}.toml"))
