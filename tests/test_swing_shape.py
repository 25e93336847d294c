"""Swings over risers the even swing shape cannot clear (issue 14: the ±0.15 m sweep's sole rows).

The terrain is run 0 of the README's ±0.15 m terrain sweep (seed 0): a 0.24 m riser 0.15 m
ahead of step 6's lift-off foot and a 0.09 m drop just before step 7's landing. Algorithm 2's
sole rows refuse it with the evenly spaced swing; the shape that lifts first must walk it with
every sole corner above the terrain (an independent profile: the MuJoCo engine's boxes).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from terrain_reference import worst_sole_clearance

from phasewalk.exceptions import TrajectoryError, UnreachableError
from phasewalk.model import load_biped
from phasewalk.problem import load_problem
from phasewalk.robustness.rough_terrain import TerrainConfig, random_problem
from phasewalk.trajectory import PARAMETERS, generate
from phasewalk.trajectory import sole as sole_module
from phasewalk.trajectory.curves import SWING_ADVANCE
from phasewalk.trajectory.reach import terrain_plan


def _entries(name: str) -> slice:
    names = [n for n, _ in PARAMETERS]
    i = sum(n for _, n in PARAMETERS[:names.index(name)])
    return slice(i, i + PARAMETERS[names.index(name)][1])


@pytest.fixture(scope="module")
def riser(problems_dir: Path):
    """Sweep run 0's problem, the robot and its terrain plan."""
    problem = random_problem(load_problem(problems_dir / "uneven_terrain.toml"),
                             TerrainConfig(), 0)
    biped = load_biped()
    return problem, biped, terrain_plan(problem, biped).plan


def test_the_riser_is_steep(riser) -> None:
    """The terrain is the one described: a 0.239 m rise between footholds 5 and 6."""
    problem, _, _ = riser
    heights = [s.terrain_height for s in problem.steps]
    assert heights[5] - heights[4] == pytest.approx(0.239, abs=1e-3)


def test_even_swing_alone_is_refused_by_the_sole_rows(riser) -> None:
    """With only the evenly spaced swing (``trajectory.shaped_swings = false``) the riser is
    refused: Algorithm 2 cannot keep the sole above it, or (with the terrain-aware ankle
    window, which lets the even swing's NLP solve) the swing that does folds the left hip
    pitch past its limit."""
    problem, biped, plan = riser
    even = dataclasses.replace(problem.trajectory, shaped_swings=False)
    with pytest.raises((TrajectoryError, UnreachableError),
                       match="sole clearance|step 6 .*hip_pitch .*outside its limits"):
        generate(plan, biped, even)


def test_lift_first_swing_clears_every_sole_corner(riser) -> None:
    """A swing that lifts first walks the terrain: the sole's box (toe and heel) stays above
    the MuJoCo terrain boxes sampled every 2 ms (within 1 mm at lift-off and touchdown), the
    step whose riser the even swing cannot clear uses it, and steps on level ground keep the
    even swing."""
    problem, biped, plan = riser
    nom = generate(plan, biped, problem.trajectory)
    shapes = [tuple(np.asarray(r.parameters)[_entries("swing_advance")]) for r in nom.steps]
    assert shapes[5] != SWING_ADVANCE and shapes[5][0] == 0.0  # step 6 lifts first
    assert shapes[0] == SWING_ADVANCE
    assert all(sh in sole_module.SWING_SHAPES for sh in shapes)
    assert worst_sole_clearance(plan, nom, biped) > -1e-3
    # the swing control points stored are the chosen shape's: P_j.x = P_1.x + a_j (P_5.x − P_1.x)
    for r, shape in zip(nom.steps, shapes, strict=True):
        ctrl = np.asarray(r.swing_control)
        for j, a in enumerate(shape):
            assert ctrl[0, 2 + j] == pytest.approx(ctrl[0, 1] + a * (ctrl[0, 5] - ctrl[0, 1]),
                                                   abs=1e-12)


def test_steep_landing_start_bounds_the_horizontal_touchdown(riser) -> None:
    """A step solved from the steep start lands within its tighter slope bound."""
    problem, biped, plan = riser
    nom = generate(plan, biped, problem.trajectory)
    for r in nom.steps:
        sigma = float(np.asarray(r.parameters)[_entries("touchdown_slope")][0])
        assert sigma in (problem.trajectory.max_touchdown_slope,
                         min(problem.trajectory.max_touchdown_slope, sole_module.STEEP_SLOPE))
        v = r.touchdown_velocity
        assert np.hypot(v[0], v[1]) <= sigma * -v[2] + 1e-6

