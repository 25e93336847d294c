"""``phasewalk plan``: the nominal plan as a table, and where a pushed state falls.

Prints the plan's steps, what the keyframe optimization changed and, for a problem with a
``[push]``, the pushed state's bundle (B(ε), R or outside) and the re-planned steps.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator, Sequence
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from phasewalk.planner import Plan
    from phasewalk.planner.keyframe_optimization import KeyframeResult
    from phasewalk.problem import Problem

__all__ = ["plan_report"]


_HEAD = (f"{'k':>2} {'stance':<6} {'foot x':>7} {'foot y':>7} {'foot z':>7} {'z_apex':>6} "
         f"{'ω':>6} {'ẋ_apex':>7} {'x_sw':>7} {'ẋ_sw':>7} {'y_sw':>7} {'ẏ_sw':>7} {'Δż_sw':>7} "
         f"{'ζ_k':>7} {'(A2)':>7}")
_UNITS = (f"{'':>2} {'':<6} {'[m]':>7} {'[m]':>7} {'[m]':>7} {'[m]':>6} {'[1/s]':>6} "
          f"{'[m/s]':>7} {'[m]':>7} {'[m/s]':>7} {'[m]':>7} {'[m/s]':>7} {'[m/s]':>7} "
          f"{'[s]':>7} {'[m/s]':>7}")


def _rows(result: Plan, residuals: Sequence[float] | None = None) -> Iterator[str]:
    """The plan table; ``residuals`` are Algorithm 2's (A2) residuals per step (or none)."""
    yield (_HEAD)
    yield (_UNITS)
    surfaces = [s.surface for s in result.steps] + [result.next_surface]
    for k, s in enumerate(result.steps):
        x, y, _, xd, yd, _ = s.switch_state
        a, b, c = s.surface
        z_apex = a * s.foot[0] + b * s.foot[1] + c - s.foot[2]
        jump = (surfaces[k + 1][0] - a) * xd + (surfaces[k + 1][1] - b) * yd
        a2 = "-" if residuals is None else f"{residuals[k]:7.4f}"
        yield (f"{s.index:>2} {s.stance.value:<6} {s.foot[0]:7.3f} {s.foot[1]:7.3f} "
              f"{s.foot[2]:7.3f} {z_apex:6.3f} {s.omega:6.3f} {s.apex_velocity:7.3f} {x:7.3f} "
              f"{xd:7.3f} {y:7.3f} {yd:7.3f} {jump:7.3f} {s.t_end:7.3f} {a2:>7}")
    f = result.next_foot
    yield (f"landing at ζ_{result.steps[-1].index}: {result.next_stance.value} foot at "
          f"({f[0]:.3f}, {f[1]:.3f}, {f[2]:.3f}) m")


def _optimization(result: KeyframeResult | None) -> Iterator[str]:
    """What the keyframe optimization changed and why."""
    if result is None:
        yield ("keyframe optimization: off (planner.optimize_keyframes = false): keyframes "
              "verbatim")
        return
    if not result.changed:
        yield ("keyframe optimization: nothing changed (the keyframes keep the legs within "
              "reach and the ż jumps within planner.zdot_jump_max)")
        return
    yield (f"keyframe optimization: {result.status}, {1e3 * result.solve_time:.1f} ms; changed "
          f"because")
    for r in result.reasons:
        yield (f"  {r}")
    yield (f"  {'k':>2} {'z_apex [m]':>17} {'ẋ_apex [m/s]':>17} {'x_sw [m]':>17}")
    for c in result.changes:
        xs = "-" if c.x_switch is None else f"{c.x_switch[0]:.3f} → {c.x_switch[1]:.3f}"
        yield (f"  {c.index:>2} {c.com_height[0]:7.3f} → {c.com_height[1]:.3f} "
              f"{c.apex_velocity[0]:7.3f} → {c.apex_velocity[1]:.3f} {xs:>17}")
    if result.jumps_before:
        yield (f"  largest ż jump at a switch {max(result.jumps_before):.3f} → "
              f"{max(result.jumps_after):.3f} m/s")


def plan_report(args: argparse.Namespace) -> Iterator[str]:
    """The lines ``phasewalk plan FILE`` prints, as they are computed (the CLI prints them).

    Raises:
        PhasewalkError: On bad input (before the first line).
    """
    from phasewalk.model import load_biped
    from phasewalk.problem import load_problem
    from phasewalk.trajectory import generate
    from phasewalk.trajectory.reach import terrain_plan
    from phasewalk.trajectory.residual import a2_residuals

    problem = load_problem(args.file)
    biped = load_biped(problem.urdf_path())
    terrain = terrain_plan(problem, biped)
    result = terrain.plan
    residuals = [r.norm for r in a2_residuals(generate(result, biped, problem.trajectory))]
    yield (f"{problem.name}: {len(result.steps)} steps, duration {result.duration:.3f} s")
    yield from _optimization(terrain.optimization)
    yield ("Δż_sw: the planned ż jump at the switch; (A2): ‖ṽ_H − ṗ_CoM,k+1(ζ_k)‖, Algorithm 2's "
          "post-impact hip-velocity mismatch")
    yield from _rows(result, residuals)
    if problem.push is not None:
        yield from _push(problem, result)


def _push(problem: Problem, nominal: Plan) -> Iterator[str]:
    """The pushed state's bundle and, when re-planning is on, the re-planned keyframes."""
    from phasewalk.planner import Automaton, pushed_state, solve_replan
    from phasewalk.problem import ReplanStrategy

    t, state = pushed_state(nominal, problem.push)
    c = Automaton.from_plan(nominal, problem.robustness).classify(t, state)
    dv = problem.push.delta_velocity
    yield (f"push Δv = ({dv[0]:g}, {dv[1]:g}, {dv[2]:g}) m/s at t = {t:.4f} s, x = {state[0]:.4f} m"
          f" (step {c.step}, {c.mode.value} stance): ẋ = {state[3]:.4f} m/s, "
          f"σ = {c.sigma:.4f} m²/s² vs ε = {problem.robustness.epsilon:g}, ρ = {c.rho:.4f}: "
          f"{c.region.name.lower()} (sagittal {c.sagittal.name.lower()}, "
          f"lateral {c.lateral.name.lower()})")
    r = problem.replanning
    if r.strategy is ReplanStrategy.NONE:
        yield ("re-planning is off (replanning.strategy = none)")
        return
    result = solve_replan(nominal, problem.planner, r, t, state, step=c.step)
    yield (f"re-plan ({r.strategy.value}, H = {r.horizon}): cost {result.cost:.4g}, "
          f"{result.status}, {result.iterations} iterations, {1e3 * result.solve_time:.2f} ms")
    yield from _rows(result.plan)
