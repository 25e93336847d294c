"""The rough-terrain scenario script (sims/rough_terrain.py): its terrains are the README's."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from phasewalk.problem import ContactModel, load_problem

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def rough():
    """The script as a module (it imports the run machinery it uses)."""
    spec = importlib.util.spec_from_file_location("rough_terrain", ROOT / "sims" / "rough_terrain.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("index", range(20))
def test_terrains_are_written_as_described(rough, index: int) -> None:
    """Rises and drops ≤ 0.2 m, heights in ±0.25 m (first 0), apex velocities in 0.35–0.5 m/s,
    desired CoM height 0.49 m, no push, the optimization on, shaped swings, enforced contact."""
    base = load_problem(ROOT / "problems" / "push_recovery.toml")
    p = rough.rough_problem(base, 0, index, True)
    h = np.array([s.terrain_height for s in p.steps])
    assert h[0] == 0.0 and np.all(np.abs(h) <= 0.25) and np.all(np.abs(np.diff(h)) <= 0.2 + 1e-4)
    v = np.array([s.apex_velocity for s in p.steps])
    assert np.all((v >= 0.35 - 1e-4) & (v <= 0.5 + 1e-4))
    assert all(s.com_height == 0.49 for s in p.steps) and p.push is None
    assert p.planner.optimize_keyframes and p.control.contact_model is ContactModel.ENFORCED
    assert p.trajectory.shaped_swings
    assert not rough.rough_problem(base, 0, index, False).planner.optimize_keyframes


def test_run1_swings_keep_the_sole_and_ankle_clear(rough) -> None:
    """Run 1 (a 0.18 m drop after a 0.25 m plateau): every swing keeps its sole's box above the
    MuJoCo terrain boxes (an independent profile) over the whole swing, to 1 mm at lift-off
    and touchdown, and its steepest swing's peak vertical acceleration stays below 60 m/s²
    (measured 31.8 with the clearance window's height over the landing foothold less half the
    rise; over the lowest foothold 27.5; over the landing foothold 72; with the ankle held over the highest foothold until s = 0.75: 131;
    with a sole-height fixed point kept unconverged after 4 passes step 5's sole went 0.106 m
    into a riser)."""
    from terrain_reference import worst_sole_clearance

    from phasewalk.model import load_biped
    from phasewalk.trajectory import generate
    from phasewalk.trajectory.reach import terrain_plan
    from phasewalk.trajectory.sole import peak_vertical_acceleration

    base = load_problem(ROOT / "problems" / "push_recovery.toml")
    problem = rough.rough_problem(base, 0, 1, True)
    biped = load_biped()
    plan = terrain_plan(problem, biped).plan
    nom = generate(plan, biped, problem.trajectory)
    assert worst_sole_clearance(plan, nom, biped) > -1e-3
    peaks = [peak_vertical_acceleration(r.swing_control, r.t_end - r.t_start) for r in nom.steps]
    assert max(peaks) < 60.0
