r"""Swing clearance: the height and window a step's swing clears (Section 6).

On level ground a step's swing clears the terrain + ``clearance`` over the middle of its swing,
s ∈ ``CLEARANCE_WINDOW`` of [ζ_{k−1}, ζ_k] (the window's one height). Over uneven ground the
clearance is terrain-aware: at Algorithm 2's sole samples in the window (and the one after it)
the ankle keeps ``clearance`` above the terrain actually under it
(:meth:`~phasewalk.trajectory.sole.SoleGround.heights`), and the window's one height drops to
the landing foothold's + ``clearance``, on a rise ``RISE_WINDOW_FRACTION`` (half) of the rise
lower (:func:`aware_window_height`); so a swing onto a drop descends once it is over the lower
patch instead of after s = 0.75, and a swing onto a rise climbs only half the rise before it is
over it (rough terrain: 47/50 walks, against 43/50 with the landing foothold's height). The
whole rise (the lowest foothold's height) spares the rises' swings more (rough terrain run 0's
rise swing 261 → 41 m/s² peak vertical acceleration) but measurably moves the closed loop's
lateral state where the centre of pressure is saturated: on ``push_recovery`` step 1's lower
swing (peak 29.8 → 9.4 m/s²; same touchdown and post-impact velocities) ends step 1 with a
lateral capture-point error of +24 mm instead of −1 mm, which step 2, CoP-y row on 81 % of its
ticks, cannot take back (hip RMS 21 mm under MuJoCo). The sole's box still clears the terrain
profile by its rows over the whole swing.

A step re-generated from inside step k (:func:`~phasewalk.trajectory.regenerate` at a
re-planning time t_r; :func:`partial_clearance`) keeps the window's one height, over max(lift-off,
stance, landing terrain), for the swing that is already under way: the lift-off terrain is the
terrain height of the foothold the swing foot left (foot k−1), not the ankle's current height,
and the clearance applies only to the part of the remaining curve [t_r, ζ_k'] that lies in the
middle of the whole swing [ζ_{k−1}, ζ_k'] (ζ_k' the re-planned landing). When t_r is past that
middle part, no clearance is required any more — the swing is coming down onto its foothold, and
only the downward touchdown (the guard) matters; the remaining curve is then only kept from
dipping more than ``clearance`` below the lower of its end points.
"""

from __future__ import annotations

import numpy as np

from phasewalk.trajectory.curves import CLEARANCE_WINDOW

__all__ = ["RISE_WINDOW_FRACTION", "aware_window_height", "partial_clearance", "step_clearance"]

RISE_WINDOW_FRACTION = 0.5
"""Terrain-aware window height on a rise: the fraction of the rise (landing above lift-off
foothold) by which the window's one height drops below the landing foothold (module docstring,
:func:`aware_window_height`). 1 (the lift-off foothold) spares a rise's swing most (rough
terrain 47/50 walks) but left ``push_recovery``'s step 2 under MuJoCo with a lateral
capture-point error of 24 mm (hip RMS 21 mm > issue 13's 2 cm); 0 (the landing foothold) is
43/50. Measured on ``push_recovery`` (hip RMS after the first landing, Pinocchio / MuJoCo [mm]):
0 → 11.8 / 12.4, 0.25 → 11.9 / 12.2, 0.5 → 13.6 / 13.1, 0.6 → 15.7 / 14.5, 0.75 → 19.3 / 17.3,
1 → 19.6 / 21.0; 0.5 keeps rough terrain's 47/50 (the same three failures as 1)."""


def aware_window_height(lift_terrain: float, landing_terrain: float) -> float:
    """The terrain-aware clearance window's one height, before the clearance is added.

    The landing foothold's height on a drop or level ground; on a rise, the landing foothold's
    height less ``RISE_WINDOW_FRACTION`` of the rise (the sole rows keep the ankle
    ``clearance`` above the terrain actually under it, so a rise's swing need not climb to the
    rise before it is over it).

    Args:
        lift_terrain: Terrain height of the lift-off foothold [m].
        landing_terrain: Terrain height of the landing foothold [m].

    Returns:
        The height [m].
    """
    return landing_terrain - RISE_WINDOW_FRACTION * max(0.0, landing_terrain - lift_terrain)


def partial_clearance(lift_off_time: float, t_start: float, t_end: float, lift_terrain: float,
                      stance_terrain: float, landing: np.ndarray, start_height: float,
                      clearance: float) -> tuple[float, tuple[float, float]]:
    """Clearance height and window of a swing re-generated from inside its step.

    The module docstring states the rule: the middle part ``CLEARANCE_WINDOW`` of the whole
    swing [lift_off_time, t_end], mapped onto the remaining curve's phase on [t_start, t_end].

    Args:
        lift_off_time: ζ_{k−1}, when the swing foot lifted off [s].
        t_start: Start of the re-generated curve (the re-planning time) [s].
        t_end: Re-planned landing instant ζ_k [s].
        lift_terrain: Terrain height of the lift-off foothold [m].
        stance_terrain: Terrain height of the stance foothold [m].
        landing: Landing foothold [m] (3).
        start_height: Ankle height at t_start [m].
        clearance: Required clearance [m].

    Returns:
        The required height [m] and the window (s_a, s_b) in the remaining curve's phase.
    """
    whole, rest = t_end - lift_off_time, t_end - t_start
    s_a, s_b = (float(np.clip((lift_off_time + w * whole - t_start) / rest, 0.0, 1.0))
                for w in CLEARANCE_WINDOW)
    if s_b - s_a > 1e-3:
        return max(lift_terrain, stance_terrain, float(landing[2])) + clearance, (s_a, s_b)
    return min(start_height, float(landing[2])) - clearance, (0.0, 1.0)


def step_clearance(lift: np.ndarray, stance_terrain: float, landing: np.ndarray, t_start: float,
                   t_end: float, clearance: float,
                   partial_lift: tuple[float, float] | None = None
                   ) -> tuple[float, tuple[float, float]]:
    """Clearance height and window of a step's swing before the terrain-aware rule (the one
    home of this rule for ``nominal._run`` and the chained steps of ``chain_run``).

    From inside the step (``partial_lift`` given) :func:`partial_clearance`; else the highest of
    the lift-off, stance and landing footholds plus ``clearance`` over ``CLEARANCE_WINDOW``.

    Args:
        lift: The swing foot's position at the start of the curve [m] (3).
        stance_terrain: Terrain height of the stance foothold [m].
        landing: Landing foothold [m] (3).
        t_start: Start of the curve [s].
        t_end: Landing instant ζ_k [s].
        clearance: Required clearance [m].
        partial_lift: (ζ_{k−1} [s], lift-off foothold's terrain height [m]) of a swing
            re-generated from inside its step, or None for a whole swing.

    Returns:
        The required height [m] and the window (s_a, s_b) in the curve's phase.
    """
    if partial_lift is not None:
        return partial_clearance(partial_lift[0], t_start, t_end, partial_lift[1],
                                 stance_terrain, landing, float(lift[2]), clearance)
    return max(lift[2], stance_terrain, landing[2]) + clearance, CLEARANCE_WINDOW
