"""The terrain-aware plan of a problem for a robot: its legs' reach read from the model, handed
as plain numbers to the planner layer's keyframe optimization, and Algorithm 1 on the result.

The keyframe optimization (:mod:`phasewalk.planner.keyframe_optimization`) lives in the
planner layer, which may not import the model; this middle-layer module may, so it is where
the robot's legs (hip joint offsets, thigh and shank, knee limits less ``KNEE_MARGIN``, the
CoM offset δ of the hip references and the swing clearance) become a
:class:`~phasewalk.planner.keyframe_optimization.LegReach`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from phasewalk.exceptions import UnreachableError
from phasewalk.model import KNEE, Biped
from phasewalk.model.ik import leg_geometry
from phasewalk.model.posture import com_offset as model_com_offset
from phasewalk.planner.keyframe_optimization import KeyframeResult, LegReach, optimize_keyframes
from phasewalk.planner.keyframes import Keyframes, Plan, plan_keyframes
from phasewalk.problem import HipReference, Problem, Stance, Trajectory
from phasewalk.trajectory.algorithm2_nlp import KNEE_MARGIN

__all__ = ["TerrainPlan", "leg_reach", "terrain_plan"]


@dataclass(frozen=True, slots=True)
class TerrainPlan:
    """A problem's plan and what the keyframe optimization did to get it.

    Attributes:
        plan: The plan (Algorithm 1 on the optimized, or verbatim, keyframes).
        optimization: The optimization's result; None when ``planner.optimize_keyframes`` is
            off.
    """

    plan: Plan
    optimization: KeyframeResult | None


def leg_reach(biped: Biped, settings: Trajectory, com_height: float) -> LegReach:
    """The legs' geometry for the keyframe optimization.

    Args:
        biped: The robot.
        settings: Trajectory settings (hip reference, swing clearance).
        com_height: The CoM height above the ground δ is taken at [m] (the keyframes' mean,
            within the optimization's bounds).

    Raises:
        UnreachableError: If no posture has its CoM that high (with ``com_offset``).
    """
    left, right = leg_geometry(biped, Stance.LEFT), leg_geometry(biped, Stance.RIGHT)
    knee = KNEE  # the left leg's knee; the right mirrors it (index + 3)
    lo = max(biped.joint_lower[knee], biped.joint_lower[knee + 3]) + KNEE_MARGIN
    hi = min(biped.joint_upper[knee], biped.joint_upper[knee + 3]) - KNEE_MARGIN
    if settings.hip_reference is HipReference.COM:
        delta = np.zeros(3)
    else:
        try:
            delta = model_com_offset(biped, com_height)
        except UnreachableError as e:
            raise UnreachableError(f"keyframe optimization: mean keyframe CoM height "
                                   f"{com_height:.4g} m: {e}") from None
    return LegReach(left.hip_offset, right.hip_offset, min(left.thigh, right.thigh),
                    min(left.shank, right.shank), float(lo), float(hi),
                    tuple(float(c) for c in delta), settings.clearance)  # type: ignore[arg-type]


def terrain_plan(problem: Problem, biped: Biped) -> TerrainPlan:
    """The problem's plan: keyframes optimized for the robot's legs (``planner.
    optimize_keyframes``, the default) or verbatim.

    Raises:
        UnreachableError: If the terrain is out of the legs' reach for every keyframe within
            the planner's bounds (the step and leg named).
        PlanningError: If the (optimized or verbatim) keyframes do not plan.
    """
    kf = Keyframes.from_steps(problem.steps)
    if not problem.planner.optimize_keyframes:
        return TerrainPlan(plan_keyframes(problem.planner, kf), None)
    pl = problem.planner
    # δ where the optimization may put the CoM: the keyframes' mean within the bounds, or, if
    # no posture has its CoM that high, the lowest bound (δ changes by millimetres per cm)
    height = float(np.clip(np.mean(kf.com_height), pl.com_height_min, pl.com_height_max))
    try:
        reach = leg_reach(biped, problem.trajectory, height)
    except UnreachableError:
        reach = leg_reach(biped, problem.trajectory, pl.com_height_min)
    result = optimize_keyframes(problem.planner, kf, reach)
    return TerrainPlan(plan_keyframes(problem.planner, result.keyframes), result)
