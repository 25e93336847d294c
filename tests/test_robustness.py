"""Robustness maps (issue 9): push-map bisection, R's bound, terrain sweep resume, forced
solver failures recorded with their status."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from phasewalk.cli import main
from phasewalk.control import Controller
from phasewalk.planner.automaton import Automaton
from phasewalk.planner.bundles import sagittal_bundles
from phasewalk.planner.keyframes import plan
from phasewalk.problem import Push, load_problem, problem_to_dict
from phasewalk.robustness import (
    Direction,
    PushMapConfig,
    RunSpec,
    RunStore,
    Strategy,
    TerrainConfig,
    compare,
    predicted_bound,
    push_map,
    run_one,
    terrain_sweep,
)
from phasewalk.robustness.push_cells import probe_duration, strategy_problem
from phasewalk.robustness.recoverability import nominal_time_at
from phasewalk.sim.result import EventKind
from phasewalk.sim.simulator import simulate
from phasewalk.trajectory import generate

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"
PUSH = str(PROBLEMS / "push_recovery.toml")


@pytest.fixture(scope="module")
def pushed():
    return load_problem(PUSH).replace(push=None)


def _probe(problem, cell, magnitude: float):
    p, on = strategy_problem(problem, cell.strategy)
    dv = [0.0, 0.0, 0.0]
    dv[cell.direction.axis] = cell.sign * magnitude
    p = p.replace(push=Push(tuple(dv), at_x=cell.at_x))
    return run_one(RunSpec("check", problem_to_dict(p), p.base_dir, on,
                           probe_duration(plan(problem), cell.step)))


def test_push_map_bisection_is_consistent_and_resumes(pushed, tmp_path):
    config = PushMapConfig(steps=(3,), phases=1, strategies=(Strategy.OFF,),
                           directions=(Direction.X,), max_speed=0.8, tol=0.1)
    meta = {"config": config.to_dict()}
    store = RunStore.open(tmp_path / "push.json", meta)
    pmap = push_map(pushed, config, store=store, workers=1)
    assert len(pmap.cells) == 2 and pmap.simulations == sum(len(c.probes) for c in pmap.cells)
    for c in pmap.cells:
        survived = [m for m, ok, _ in c.probes if ok]
        failed = [m for m, ok, _ in c.probes if not ok]
        assert c.limit == (max(survived) if survived else 0.0)
        if c.first_failure is not None:
            assert math.isclose(c.first_failure - c.limit, config.tol)
            assert c.first_failure in failed
    # Where the bisection found a boundary, re-running it gives the same answer.
    c = next(c for c in pmap.cells if c.first_failure is not None and c.limit > 0)
    assert _probe(pushed, c, c.limit).survived
    assert not _probe(pushed, c, c.first_failure).survived
    # Resuming from the file runs nothing and gives the same map.
    again = push_map(pushed, config, store=RunStore.open(tmp_path / "push.json", meta),
                     workers=1)
    assert again.simulations == 0 and again.cells == pmap.cells
    saved = json.loads((tmp_path / "push.json").read_text())
    assert saved["summary"]["cells"][0]["limit"] == pmap.cells[0].limit
    rows = compare(pmap, plan(pushed), pushed.robustness)
    assert len(rows) == 2
    assert all(math.isclose(r.margin, r.measured - r.bound.magnitude) for r in rows)


@pytest.mark.parametrize("sign", [1, -1])
def test_r_bound_agrees_with_sagittal_bundles(pushed, sign):
    nominal = plan(pushed)
    auto = Automaton.from_plan(nominal, pushed.robustness)
    at_x = 0.6
    b = predicted_bound(nominal, pushed.robustness, 3, at_x, Direction.X, sign)
    t = nominal_time_at(nominal, 3, at_x)
    p, v, _ = nominal.com_at(t)
    assert abs(float(p[0]) - at_x) < 1e-6
    row = np.array(auto.table.full())[auto.position(3)]
    xf, _, w, va, xs = row[:5]

    def evaluate(d: float):
        return [float(o) for o in sagittal_bundles()(float(p[0]), float(v[0]) + sign * d, xf,
                                                     w, va, xs, auto.epsilon, auto.u_max,
                                                     auto.recovery_phase, auto.w_max)][:5]

    sigma, _, rho, inside, _ = evaluate(b.magnitude * (1 - 1e-6))
    assert inside == 1.0 and evaluate(b.magnitude * (1 + 1e-4))[3] == 0.0
    assert 0.0 < b.magnitude < 1.0
    if sign > 0:  # |σ₀ + 2ẋΔ + Δ²| = ρ at the bound, as the closed form says
        assert math.isclose(abs(sigma), rho, rel_tol=1e-4)
        assert math.isclose(b.sigma0 + 2 * b.velocity * b.magnitude + b.magnitude**2, b.rho,
                            rel_tol=1e-9)
    else:  # backwards, R's positive-speed condition binds first: ẋ² reaches 0 on recovery
        assert abs(sigma) < rho and abs(evaluate(b.magnitude)[4]) < 1e-3


def test_terrain_sweep_writes_json_and_resumes(tmp_path):
    base = load_problem(PROBLEMS / "uneven_terrain.toml")
    config = TerrainConfig(runs=3, seed=0, duration=0.4)
    meta = {"config": config.to_dict()}
    path = tmp_path / "terrain.json"
    stats, ran = terrain_sweep(base, config, store=RunStore.open(path, meta), workers=2)
    assert ran == 3 and stats.runs == 3
    data = json.loads(path.read_text())
    assert sorted(data["runs"]) == ["run0000", "run0001", "run0002"]
    assert data["summary"]["runs"] == 3
    stats2, ran2 = terrain_sweep(base, config, store=RunStore.open(path, meta), workers=2)
    assert ran2 == 0 and stats2 == stats
    with pytest.raises(Exception, match="other settings"):
        RunStore.open(path, {"config": {**config.to_dict(), "seed": 1}})


def test_infeasible_replans_are_recorded_with_status(pushed):
    r = dataclasses.replace(pushed.replanning, step_length_min=0.58, step_length_max=0.6,
                            apex_velocity_min=1.4, apex_velocity_max=1.5)
    problem = pushed.replace(push=Push((0.3, 0.0, 0.0), at_x=0.7), replanning=r)
    rec = run_one(RunSpec("nlp", problem_to_dict(problem), problem.base_dir, True, 1.9))
    assert rec.replans == 0 and rec.replan_failures
    # IPOPT's own infeasibility verdicts (measured: Infeasible_Problem_Detected), nothing else.
    assert all(s in ("Infeasible_Problem_Detected", "Local_Infeasibility")
               for s in rec.replan_failures), rec.replan_failures


def test_qp_failure_is_an_outcome_with_status(pushed):
    from phasewalk.model.biped import load_biped

    biped = load_biped(pushed.urdf_path())
    nominal_plan = plan(pushed)
    nominal = generate(nominal_plan, biped, pushed.trajectory)
    crossed = Controller(biped, pushed.control, torque_limit=np.full(6, -1.0))  # l > u
    result = simulate(pushed, nominal, plan=nominal_plan, biped=biped, controller=crossed,
                      duration=0.1)
    assert not result.outcome.completed
    assert result.outcome.reason.startswith("solver failure: PROXQP_")
    kinds = [e.kind for e in result.events]
    assert EventKind.SOLVER_FAILURE in kinds and "proxqp failed with status" in result.events[0].text


def test_sweep_cli_rejects_unknown_strategy(capsys):
    assert main(["sweep", "push", "--problem", PUSH, "--strategies", "off,sideways"]) == 2
    assert "sideways" in capsys.readouterr().err


def test_resume_refuses_another_problem_naming_the_setting(tmp_path):
    """A results file of one problem is not resumed with an edited problem: the message names
    the first differing key, steps counted from 1."""
    base = load_problem(PROBLEMS / "uneven_terrain.toml")
    meta = {"sweep": "terrain", "problem": problem_to_dict(base), "config": {"runs": 1}}
    path = tmp_path / "t.json"
    RunStore.open(path, meta).save()
    steps = list(base.steps)
    steps[3] = dataclasses.replace(steps[3], apex_velocity=0.41)
    edited = {**meta, "problem": problem_to_dict(base.replace(steps=tuple(steps)))}
    with pytest.raises(Exception, match=r"problem\.steps\[k=4\]\.apex_velocity is "
                                        rf"{base.steps[3].apex_velocity} "
                                        r"in the file, 0\.41 now"):
        RunStore.open(path, edited)
    grown = {**meta, "config": {"runs": 5}}
    assert RunStore.open(path, grown, ("config.runs",)).meta["config"]["runs"] == 5
    with pytest.raises(Exception, match=r"config\.runs is 1 in the file, 5 now"):
        RunStore.open(path, grown)


class _Threshold:
    """A backend standing in for the simulator: a push survives iff its magnitude <= limit."""

    name = "threshold"

    def __init__(self, limit: float) -> None:
        self.limit, self.keys = limit, []

    def submit(self, spec):
        from concurrent.futures import Future

        from phasewalk.robustness import RunRecord

        self.keys.append(spec.key)
        dv = max(abs(v) for v in spec.problem["push"]["delta_velocity"])
        f = Future()
        f.set_result(RunRecord(spec.key, dv <= self.limit + 1e-12, "" if dv <= self.limit
                               else "fell", 1.0, 3))
        return f

    def died(self, error):
        return False

    def close(self):
        pass


def test_push_map_grows_reusing_its_probes(pushed, tmp_path):
    """Bisection finds the stand-in's threshold on the tol grid; a map grown to another
    direction and phase count runs only the new cells' probes and keeps the old cells."""
    from phasewalk.robustness import Pool

    path = tmp_path / "grow.json"
    small = PushMapConfig(steps=(3,), phases=1, strategies=(Strategy.OFF,),
                          directions=(Direction.X,), max_speed=1.0, tol=0.1)
    growable = ("config.steps", "config.phases", "config.strategies", "config.directions")
    pool = Pool(workers=1)
    pool._backend = first = _Threshold(0.55)
    before = push_map(pushed, small, store=RunStore.open(path, {"config": small.to_dict()},
                                                         growable), pool=pool)
    assert all(c.limit == 0.5 and c.first_failure == 0.6 for c in before.cells)
    assert before.simulations == len(first.keys) == 2 * 4  # 1.0 x, 0.5 ok, 0.7 x, 0.6 x
    big = dataclasses.replace(small, directions=(Direction.X, Direction.Y), phases=1)
    pool._backend = second = _Threshold(0.55)
    after = push_map(pushed, big, store=RunStore.open(path, {"config": big.to_dict()},
                                                      growable), pool=pool)
    assert all("|y" in k for k in second.keys) and after.simulations == len(second.keys) > 0
    assert [c for c in after.cells if c.direction is Direction.X] == list(before.cells)
