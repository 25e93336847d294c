"""Benchmark of Algorithm 1: the 8-step uneven-terrain plan beside numerical integration."""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from phasewalk.bench.core import Row, Timing, time_call
from phasewalk.bundled import bundled_problem
from phasewalk.exceptions import PhasewalkError
from phasewalk.planner import Plan, plan
from phasewalk.problem import Problem, load_problem

__all__ = ["suite"]

_PROBLEM = "uneven_terrain.toml"


def _integrated(problem: Problem, nominal: Plan) -> float:
    """Baseline: the sagittal and lateral flows of the same plan by solve_ivp (DOP853), each
    step ended by the event ẋ² = curve of the next step (the switch), as a planner without the
    closed form would. Returns the last landing instant [s]."""
    t, state = 0.0, np.array(nominal.steps[0].start_state)[[0, 1, 3, 4]]
    nxt = [(s.omega, s.foot[0], s.apex_velocity) for s in nominal.steps[1:]]
    nxt.append((nominal.next_omega, nominal.next_foot[0], nominal.next_apex_velocity))
    for s, (w2, f2, v2) in zip(nominal.steps, nxt, strict=True):
        fx, fy, w = s.foot[0], s.foot[1], s.omega

        def rhs(_t: float, q: np.ndarray, fx: float = fx, fy: float = fy,
                w: float = w) -> list[float]:
            return [q[2], q[3], w * w * (q[0] - fx), w * w * (q[1] - fy)]

        def switch(_t: float, q: np.ndarray, w2: float = w2, f2: float = f2,
                   v2: float = v2) -> float:
            return q[2] ** 2 - v2**2 - w2**2 * (q[0] - f2) ** 2

        switch.terminal = True  # type: ignore[attr-defined]
        sol = solve_ivp(rhs, (t, t + 5.0), state, method="DOP853", rtol=1e-10, atol=1e-12,
                        events=switch)
        t, state = float(sol.t[-1]), sol.y[:, -1]
    return t


def suite(quick: bool) -> list[Row]:
    """Time Algorithm 1 on problems/uneven_terrain.toml (8 footholds) after its Functions are
    built, beside the solve_ivp baseline."""
    problem = load_problem(bundled_problem(_PROBLEM))
    nominal = plan(problem)
    repeats = 5 if quick else 30
    ours = time_call(lambda: plan(problem), repeats=repeats)
    base = time_call(lambda: _integrated(problem, nominal), repeats=max(3, repeats // 3))
    return [Row(f"Algorithm 1, {problem.n_steps}-foothold uneven plan (Plan + com Function)",
                ours, "solve_ivp DOP853 of Eq. 4 with switch events", base, "< 50 ms", 0.05),
            *_symbolic_rows(problem, ours, repeats)]


def _symbolic_rows(problem: Problem, numeric: Timing, repeats: int) -> list[Row]:
    """Algorithm 1 as one generated Function, and the keyframe optimization, each beside the
    numeric planner plan() timed above."""
    from phasewalk.bench.codegen import cached_library
    from phasewalk.model import load_biped
    from phasewalk.planner.keyframe_optimization import optimize_keyframes
    from phasewalk.planner.keyframes import Keyframes
    from phasewalk.planner.state_space_planner import algorithm1
    from phasewalk.trajectory.reach import leg_reach

    kf = Keyframes.from_steps(problem.steps)
    f = algorithm1(len(kf.foot_x))
    pl = problem.planner
    args = [kf.foot_x, kf.terrain_height, kf.apex_velocity, kf.com_height,
            np.zeros((3, len(kf.foot_x))), np.zeros(len(kf.foot_x)), 1.0, pl.initial_y,
            pl.step_width, pl.initial_y + 0.5 * pl.step_width, pl.initial_x, pl.initial_y, 0.0,
            0.0, 0.0, 0.0, pl.gravity, 1.0]
    rows = []
    try:
        generated = cached_library([f], "phasewalk_algorithm1").load(f.name())
    except PhasewalkError:  # no C compiler: only the optimization row
        generated = None
    if generated is not None:
        rows.append(Row(f"Algorithm 1 as one Function, generated C (-O3), {problem.n_steps} "
                        "footholds", time_call(lambda: generated(*args), repeats=repeats,
                                               number=20),
                        "numeric planner plan() (the Function in CasADi's VM + Plan records)",
                        numeric, "<= 1 ms", 1e-3))
    reach = leg_reach(load_biped(problem.urdf_path()), problem.trajectory,
                      float(np.mean(kf.com_height)))
    optimize_keyframes(pl, kf, reach)  # builds the NLP once
    rows.append(Row(f"keyframe optimization, {problem.n_steps} footholds (uneven terrain, "
                    "IPOPT)", time_call(lambda: optimize_keyframes(pl, kf, reach),
                                        repeats=max(3, repeats // 2)),
                    "numeric planner plan()", numeric, "<= 20 ms", 0.02))
    return rows
