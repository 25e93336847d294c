"""Tests of Algorithm 1 as one symbolic Function (planner/state_space_planner.py)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from phasewalk.codegen import c_compiler, compile_library, generate_library
from phasewalk.planner import Keyframes, Plan, plan, plan_from_state
from phasewalk.planner.state_space_planner import algorithm1
from phasewalk.problem import Problem, Stance, load_problem

DATA = Path(__file__).resolve().parent / "data"
# Numbers of the numeric keyframes._solve that the Function replaced, recorded with
# tests/data/record_algorithm1_reference.py before the change.
REFERENCE = json.loads((DATA / "algorithm1_reference.json").read_text())


def _varied(uneven: Problem) -> Problem:
    steps = tuple(dataclasses.replace(s, apex_velocity=v, com_height=h) for s, v, h in
                  zip(uneven.steps, [0.5, 0.35, 0.42, 0.47, 0.38, 0.45, 0.4, 0.5],
                      [0.49, 0.47, 0.52, 0.5, 0.46, 0.49, 0.51, 0.48], strict=True))
    return uneven.replace(steps=steps, planner=dataclasses.replace(
        uneven.planner, first_stance=Stance.RIGHT, initial_y=0.03))


def _replan_pushed(uneven: Problem) -> Plan:
    nominal = plan(uneven)
    s = nominal.steps[2]
    kf = nominal.keyframes
    sub = Keyframes(*(getattr(kf, f.name)[2:] for f in dataclasses.fields(kf)))
    sub = dataclasses.replace(sub, surfaces=(s.surface,) + (None,) * (len(sub.foot_x) - 1))
    inp = REFERENCE["replan_pushed_input"]
    return plan_from_state(uneven.planner, sub, inp["state"], inp["t"], first_index=3,
                           first_stance=s.stance, first_foot_y=s.foot[1])


def _cases(problems_dir: Path) -> dict[str, Plan]:
    uneven = load_problem(problems_dir / "uneven_terrain.toml")
    out = {name: plan(load_problem(problems_dir / f"{name}.toml"))
           for name in ("flat_terrain", "uneven_terrain", "push_recovery")}
    out["varied"] = plan(_varied(uneven))
    out["replan_pushed"] = _replan_pushed(uneven)
    return out


def _inputs(p: Plan, t: float) -> dict[str, object]:
    """The Function inputs of a plan from t = 0 (constructed surfaces)."""
    kf = p.keyframes
    first = p.steps[0]
    return {"foot_x": kf.foot_x, "terrain_height": kf.terrain_height,
            "apex_velocity": kf.apex_velocity, "com_height": kf.com_height,
            "surfaces": ca.DM.zeros(3, len(kf.foot_x)), "explicit": ca.DM.zeros(len(kf.foot_x)),
            "first_side": 1.0 if first.stance is Stance.LEFT else -1.0, "y_line": p.y_line,
            "step_width": 0.2, "first_foot_y": first.foot[1], "x0": first.start_state[0],
            "y0": first.start_state[1], "xd0": 0.0, "yd0": 0.0, "from_state": 0.0, "t0": 0.0,
            "gravity": p.gravity, "t": t}


def test_plan_matches_previous_implementation(problems_dir: Path) -> None:
    """plan() and plan_from_state() agree with the replaced numeric implementation to 1e-10."""
    for name, p in _cases(problems_dir).items():
        ref = REFERENCE[name]
        assert len(p.steps) == len(ref["steps"])
        for a, b in zip(p.steps, ref["steps"], strict=True):
            assert a.index == b["index"] and a.stance.value == b["stance"]
            for f in ("foot", "surface", "omega", "apex_velocity", "t_start", "t_end",
                      "start_state", "switch_state"):
                assert np.allclose(getattr(a, f), b[f], rtol=0, atol=1e-10), (name, a.index, f)
        for f in ("next_foot", "next_surface", "next_omega", "next_apex_velocity"):
            assert np.allclose(getattr(p, f), ref[f], rtol=0, atol=1e-10), (name, f)
        n_grid = len(ref["com"]) - len(p.steps)
        for i, row in enumerate(ref["com"]):
            # at ζ_k itself compare the post-switch values at each plan's own ζ_k (the two
            # landing instants differ in the last bit, and the step there is decided by <)
            t = row[0] if i < n_grid else p.steps[i - n_grid].t_end
            if not p.t_start <= t <= p.t_end:
                continue  # outside, both extend a flow by e^{ωt}: round-off only grows
            assert np.allclose(np.concatenate(p.com_at(t)), row[1:], rtol=0, atol=1e-10), \
                (name, t)


def test_function_outputs_are_the_plan(uneven_problem: Problem) -> None:
    """The Function's switch states, ζ_k and p_CoM(t) equal plan()'s to 1e-12."""
    p = plan(uneven_problem)
    f = algorithm1(len(p.keyframes.foot_x))
    for t in np.linspace(p.t_start, p.t_end, 17):
        out = f(**_inputs(p, float(t)))
        ref = np.concatenate(p.com_at(float(t)))
        got = np.concatenate([np.array(out[k]).ravel() for k in ("p", "v", "a")])
        assert np.allclose(got, ref, rtol=0, atol=1e-12)
    out = f(**_inputs(p, 0.0))
    assert np.allclose(np.array(out["t_end"]).ravel(), p.landing_instants, rtol=0, atol=1e-12)
    assert np.allclose(np.array(out["switch_state"]).T, [s.switch_state for s in p.steps],
                       rtol=0, atol=1e-12)
    assert float(out["fixed_point_change"]) < 1e-12


def test_function_com_matches_scipy_integration(uneven_problem: Problem) -> None:
    """p_CoM(t) of the Function follows Eq. 4 integrated by scipy from each step's start."""
    p = plan(uneven_problem)
    f = algorithm1(len(p.keyframes.foot_x))
    for s in p.steps:
        w, (fx, fy, _), st = s.omega, s.foot, s.start_state
        sol = solve_ivp(lambda _t, q, w=w, fx=fx, fy=fy: [q[2], q[3], w * w * (q[0] - fx),
                                                           w * w * (q[1] - fy)],
                        (s.t_start, s.t_end), [st[0], st[1], st[3], st[4]], method="DOP853",
                        rtol=1e-12, atol=1e-13, dense_output=True)
        for t in np.linspace(s.t_start, s.t_end, 7)[:-1]:
            out = f(**_inputs(p, float(t)))
            pos, vel = np.array(out["p"]).ravel(), np.array(out["v"]).ravel()
            x, y, xd, yd = sol.sol(t)
            assert np.allclose([pos[0], pos[1], vel[0], vel[1]], [x, y, xd, yd], atol=1e-9)
            assert pos[2] == pytest.approx(np.dot(s.surface, [pos[0], pos[1], 1.0]), abs=1e-12)


def test_derivatives_match_finite_differences(uneven_problem: Problem) -> None:
    """∂ζ_k/∂(apex velocities, CoM heights) of the Function match central differences."""
    p = plan(uneven_problem)
    m = len(p.keyframes.foot_x)
    f = algorithm1(m)
    args = _inputs(p, 0.0)
    v, h = ca.MX.sym("v", m), ca.MX.sym("h", m)
    sym = dict(args, apex_velocity=v, com_height=h)
    t_end = f(**sym)["t_end"]
    jac = ca.Function("landing_jacobian", [v, h], [ca.jacobian(t_end, ca.vertcat(v, h))])
    v0, h0 = np.array(p.keyframes.apex_velocity), np.array(p.keyframes.com_height)
    analytic = np.array(jac(v0, h0))
    eps = 1e-6
    for j in range(2 * m):
        d = np.zeros(2 * m)
        d[j] = eps
        hi = np.array(f(**dict(args, apex_velocity=v0 + d[:m], com_height=h0 + d[m:]))["t_end"])
        lo = np.array(f(**dict(args, apex_velocity=v0 - d[:m], com_height=h0 - d[m:]))["t_end"])
        fd = ((hi - lo) / (2 * eps)).ravel()
        assert np.allclose(analytic[:, j], fd, rtol=1e-5, atol=1e-7), j


@pytest.mark.skipif(c_compiler() is None, reason="no C compiler")
def test_generated_c_matches(tmp_path: Path, uneven_problem: Problem) -> None:
    """The Function generated as C and compiled gives the same plan to 1e-12."""
    p = plan(uneven_problem)
    f = algorithm1(len(p.keyframes.foot_x))
    lib = compile_library(generate_library([f], tmp_path, "algorithm1_test"), flags=("-O1",))
    g = lib.load(f.name())
    for t in (0.3, 1.7, 3.2):
        a, b = f(**_inputs(p, t)), g(**_inputs(p, t))
        for k in a:
            assert np.allclose(np.array(a[k]), np.array(b[k]), rtol=0, atol=1e-12), k
