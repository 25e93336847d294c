"""Re-planning in the middle layer: regenerate a trajectory from a step on, in parts.

:func:`regenerate` keeps the records before step k and runs Algorithm 2 for the new plan's
steps (all, or only the first few: what the robot needs before its next landings);
:func:`complete` adds the rest. Both start each solve from the previous trajectory's solution
of the same step (a re-plan changes little), which is where that warm start lives: the
re-planned step and the next at the old solution, the later steps from the old heights and
the sole heights of the old touchdown velocity (:data:`GUESSED_VELOCITIES`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from phasewalk.exceptions import PhasewalkError
from phasewalk.model import Biped
from phasewalk.planner import Plan
from phasewalk.problem import Trajectory
from phasewalk.trajectory.algorithm2_solver import SolverChoice, Touchdown
from phasewalk.trajectory.chain import ChainedAlgorithm2
from phasewalk.trajectory.chain_run import run_chained
from phasewalk.trajectory.nominal import NominalTrajectory, StepRecord, _ground, _run

__all__ = ["GUESSED_VELOCITIES", "complete", "extend", "regenerate"]

GUESSED_VELOCITIES = 2
"""Steps of a regeneration (the re-planned step k and k+1) whose Algorithm 2 starts at the old
solution; the later ones, and those :func:`complete` adds, start from the naive touchdown
velocity with their old heights (measured on the re-plan bench's pushes with the generated
SQP: the old solution is the better start for steps k and k+1 (4.6 against 8.6 ms for both,
median), the naive velocity for the later ones, whose old touchdown velocities it diverged
from on most pushes)."""


def regenerate(nominal: NominalTrajectory, new_plan: Plan, biped: Biped, *,
               from_step: int | None = None, settings: Trajectory | None = None,
               touchdown: Touchdown = Touchdown.OPTIMAL, solver: SolverChoice = "ipopt",
               steps: int | None = None, guessed: int = GUESSED_VELOCITIES
               ) -> NominalTrajectory:
    """Re-plan: keep the records before ``from_step``, regenerate the new plan's steps.

    The new plan's first step starts at its t_start (ζ_{k−1}, or a re-planning time inside
    step k); its swing and trunk curves start from what the old nominal's step k gives at
    t_start (:meth:`NominalTrajectory.step_reference`: the step's curves, extended linearly
    outside its window, as the simulator tracks them — so after an early touchdown, while t is
    still before the planned ζ_{k−1}, step k's own reference, not step k−1's), so p stays C¹
    across the re-plan. The result describes the walk from the re-planning time
    on: on [ζ_{k−1}, t_start) its ``outputs`` extend the new step k backwards rather than
    repeating the old curve (the simulator keeps the references in effect at each impact for
    the reset map). It keeps the nominal's ``com_offset``. Its swing clearance follows the
    mid-step rule of the module docstring, with ζ_{k−1} and the lift-off foothold of the kept
    step k−1 (for k = 1: the nominal's first t_start and terrain height 0 of
    ``initial_swing_foot``).

    Args:
        nominal: The current nominal trajectory.
        new_plan: The re-planned CoM plan (``plan_from_state``), starting with step k.
        biped: The robot.
        from_step: k; None for the new plan's first step index.
        settings: Settings; None keeps the nominal's.
        touchdown: As :func:`generate`.
        solver: As :func:`generate`.
        steps: Regenerate only the new plan's first ``steps`` steps (e.g. 2: the re-planned
            step and the next, what the robot needs before its second landing); the rest
            follows with :func:`complete`. None: all.
        guessed: How many of the new plan's first steps start Algorithm 2 at their old
            solution (:data:`GUESSED_VELOCITIES`, the re-plan's measured choice); the later
            ones start from the naive touchdown velocity with their old heights.

    Raises:
        PhasewalkError: If ``from_step`` is not the new plan's first step, the nominal has no
            step k, or its stance differs from the new plan's.
        UnreachableError, TrajectoryError: As :func:`generate`.
    """
    settings = nominal.settings if settings is None else settings
    first = new_plan.steps[0]
    k = first.index if from_step is None else from_step
    if k != first.index:
        raise PhasewalkError(f"regenerate: from_step = {k} but the new plan starts with step "
                             f"{first.index}")
    kept = [r for r in nominal.steps if r.index < k]
    t0 = first.t_start
    old = nominal.record(k)
    if old.stance is not first.stance:
        raise PhasewalkError(f"regenerate: step {k} has stance {first.stance.value} in the new "
                             f"plan but {old.stance.value} in the nominal")
    p, dp, _ = nominal.step_reference(k, t0)
    lift_off = ((kept[-1].t_end, float(kept[-1].stance_ankle[2])) if kept
                else (nominal.steps[0].t_start, 0.0))
    offset = nominal.com_offset
    ground = nominal.ground if len(nominal.ground) else _ground(nominal.plan)
    records = kept + _steps(solver, new_plan, biped, settings, offset, 0, p[6:9], dp[6:9],
                            p[3:6], dp[3:6], touchdown, first_lift=lift_off, stop=steps,
                            guesses=_guesses(nominal), ground=ground,
                            guess_velocities=guessed,
                            guess_multipliers=_multipliers(nominal))
    return NominalTrajectory(new_plan, tuple(records), settings, offset, ground)


def extend(partial: NominalTrajectory, nominal: NominalTrajectory, biped: Biped, *,
           touchdown: Touchdown = Touchdown.OPTIMAL, solver: SolverChoice = "ipopt",
           steps: int | None = None, guessed: int = GUESSED_VELOCITIES) -> NominalTrajectory:
    """A partial :func:`regenerate` of ``nominal`` carried on to its new plan's first
    ``steps`` steps (None: all): the same solves, from the same starts, as one
    :func:`regenerate` with ``steps`` and ``guessed`` would make (the first ``guessed`` steps
    at their old solutions, the later ones from the naive touchdown velocity with their old
    heights), so
    that a caller can regenerate step k, look at it, and add k+1, k+2, … only if it needs
    them. ``partial`` is returned as is when it already has those steps.

    Args:
        partial: The result of ``regenerate(nominal, plan, ..., steps=n)`` (n ≥ 1).
        nominal: The trajectory it was regenerated from (its solutions start the solves).
        biped: The robot.
        touchdown: As :func:`regenerate`.
        solver: As :func:`regenerate`.
        steps: How many of the new plan's steps the result has; None: all.
        guessed: As :func:`regenerate` (the partial regeneration's).

    Returns:
        ``partial`` with Algorithm 2's records of the new plan's steps after its last one, up
        to the first ``steps`` (the plan, settings, ``com_offset`` and ground of
        ``partial``); ``partial`` itself when it already has them.

    Raises:
        UnreachableError, TrajectoryError: As :func:`generate`.
    """
    i = _next_step(partial)
    end = len(partial.plan.steps) if steps is None else min(steps, len(partial.plan.steps))
    if i >= end:
        return partial
    ground = nominal.ground if len(nominal.ground) else _ground(nominal.plan)
    return _carried_on(partial, i, biped, solver, touchdown, stop=end,
                       guesses=_guesses(nominal), ground=ground,
                       guess_velocities=max(guessed - i, 0),
                       guess_multipliers=_multipliers(nominal))


def _next_step(partial: NominalTrajectory) -> int:
    """Position in ``partial``'s plan of the first step it has no record of."""
    last = partial.steps[-1].index
    return next(j for j, s in enumerate(partial.plan.steps) if s.index == last) + 1


def _carried_on(partial: NominalTrajectory, i: int, biped: Biped, solver: SolverChoice,
                touchdown: Touchdown, **named: Any) -> NominalTrajectory:
    """``partial`` with Algorithm 2 run on from its plan's step at position ``i``, started from
    its last record's post-impact velocities (what :func:`extend` and :func:`complete` share;
    ``named``: ``nominal._run``'s keywords, e.g. ``stop``, ``guesses``)."""
    plan, last = partial.plan, partial.steps[-1]
    rest = _steps(solver, plan, biped, partial.settings, partial.com_offset, i,
                  np.array(plan.steps[i - 1].foot), last.post_swing_velocity.copy(),
                  np.zeros(3), last.post_trunk_rate.copy(), touchdown, **named)
    return NominalTrajectory(plan, partial.steps + tuple(rest), partial.settings,
                             partial.com_offset, partial.ground)


def _steps(solver: SolverChoice, *args: Any, **named: Any) -> list[StepRecord]:
    """Algorithm 2 for a run of plan steps (``nominal._run``'s arguments but the solver):
    through the generated chains when ``solver`` is a :class:`ChainedAlgorithm2`
    (:func:`~phasewalk.trajectory.chain_run.run_chained`), else step by step."""
    if isinstance(solver, ChainedAlgorithm2):
        return run_chained(solver, *args, **named)
    plan, biped, settings, offset, start, lift, lift_v, trunk0, trunk_v, touchdown = args
    return _run(plan, biped, settings, offset, start, lift, lift_v, trunk0, trunk_v, touchdown,
                solver, **named)


def _guesses(nominal: NominalTrajectory) -> dict[int, np.ndarray]:
    """Algorithm 2's solutions x = (touchdown velocity, free swing heights) of a trajectory's
    steps, by index: the start points of its re-generation."""
    return {r.index: np.concatenate((r.touchdown_velocity, np.asarray(r.swing_control)[2, 2:5]))
            for r in nominal.steps}


def _multipliers(nominal: NominalTrajectory) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """The multipliers (lam_x, lam_g) of a trajectory's solutions, by index, where its records
    keep them: with the solutions of :func:`_guesses` the primal-dual start of a solver that
    takes one (IPOPT with ``warm_start_init_point``, e.g.
    :func:`~phasewalk.trajectory.solver_options.replan_ipopt_options`)."""
    return {r.index: r.multipliers for r in nominal.steps if r.multipliers is not None}


def complete(nominal: NominalTrajectory, biped: Biped, *, touchdown: Touchdown = Touchdown.OPTIMAL,
             solver: SolverChoice = "ipopt", previous: NominalTrajectory | None = None
             ) -> NominalTrajectory:
    """The plan's remaining steps after a partial :func:`regenerate` (Algorithm 2 from the
    last record's post-impact velocities on); a complete trajectory is returned as is.
    ``previous``: the trajectory before the re-plan, whose solutions start the solves.

    Raises:
        UnreachableError, TrajectoryError: As :func:`generate`.
    """
    if nominal.complete:
        return nominal
    return _carried_on(nominal, _next_step(nominal), biped, solver, touchdown,
                       guesses=None if previous is None else _guesses(previous),
                       ground=nominal.ground if len(nominal.ground) else None,
                       guess_velocities=0)
