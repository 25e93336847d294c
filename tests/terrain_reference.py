"""An independent terrain reference for the swing tests: the MuJoCo engine's step ground."""

from __future__ import annotations

import numpy as np

from phasewalk.sim.mjcf import terrain_boxes


def ground_under(boxes: list[tuple[float, float, float]], x0: float, x1: float) -> float:
    """Highest terrain [m] over [x0, x1] of the step ground (the MuJoCo engine's boxes)."""
    return max(z for a, b, z in boxes if b > x0 and a < x1)


def worst_sole_clearance(plan, nominal, biped, dt: float = 0.002) -> float:
    """Smallest height [m] of the level sole (toe and heel included) above the step ground of the
    plan's footholds over every swing, sampled every ``dt`` [s] except ``dt`` at lift-off and
    touchdown."""
    feet = np.array([s.foot for s in plan.steps] + [plan.next_foot])
    boxes = terrain_boxes(feet)
    half = biped.foot.length / 2
    worst = np.inf
    for s in plan.steps:
        for t in np.arange(s.t_start + dt, s.t_end - dt, dt):
            ankle = nominal.at(float(t))[0][6:9]
            worst = min(worst, ankle[2] - ground_under(boxes, ankle[0] - half, ankle[0] + half))
    return float(worst)
